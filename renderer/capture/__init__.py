"""Cube capture: the three strategies and the measurement of `auto`, and GGX prefiltering."""
