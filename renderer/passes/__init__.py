"""Render passes: the frame, the sky, shadow maps and shadow cubes, debug overlays."""
