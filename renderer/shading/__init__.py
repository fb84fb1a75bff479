"""Shading programs and draw state: forward program variants, lights packing, environment, the draw list."""
