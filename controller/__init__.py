"""Swarm controller: Boids forces, obstacle avoidance, escape behaviour, neighbour tracking.

Pure numpy/scipy/filterpy; no I/O, no rendering (see DESIGN.md).
"""

from controller.escape import (
    AgentState,
    Decision,
    EscapeController,
    EscapeMode,
    LedCode,
    Message,
    Neighbours,
)
from controller.params import SwarmParams

__all__ = [
    "AgentState",
    "Decision",
    "EscapeController",
    "EscapeMode",
    "LedCode",
    "Message",
    "Neighbours",
    "SwarmParams",
]
