"""Bounds, per-face culling and levels of detail, in numpy: world spheres, clusters, capture plans, round gprims' levels, shading rates."""
