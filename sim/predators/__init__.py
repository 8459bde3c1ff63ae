"""Predator behaviours: one module per behaviour, all ``PredatorPolicy`` implementations."""

from sim.predators.base import PredatorPolicy, StopAfter
from sim.predators.centre import ToCentre
from sim.predators.chase import HumanChase
from sim.predators.hunt import HuntNearest
from sim.predators.waypoints import ScriptedWaypoints

__all__ = ["HumanChase", "HuntNearest", "PredatorPolicy", "ScriptedWaypoints", "StopAfter", "ToCentre"]
