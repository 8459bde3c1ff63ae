"""Synthetic data: UV camera frames of blinking LEDs (analytic and pyrender renderers)."""
