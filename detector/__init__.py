"""Predator detector: a small CNN, its training and bounding-sphere localisation.

Not implemented yet (tracked by the detector issue).
"""
