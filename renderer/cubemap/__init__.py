"""Cubemap conventions of SPEC §4 in numpy only: face axes and texel directions, layouts, SH9."""
