"""The mesh program targets each capture strategy draws with, and the GLSL extensions they need."""

from __future__ import annotations

from ..gl.constants import CaptureTarget

LAYER_EXTENSION = ("GL_ARB_shader_viewport_layer_array",)  # gl_Layer in a vertex shader
# gl_BaseInstanceARB: a draw's first instance row, and a capture run's face mask
DRAW_PARAMETERS_EXTENSION = ("GL_ARB_shader_draw_parameters",)


def capture_extensions(target: CaptureTarget) -> tuple[str, ...]:
    """The GLSL extensions a mesh program for `target` needs."""
    return {CaptureTarget.FRAME: DRAW_PARAMETERS_EXTENSION, CaptureTarget.GS: DRAW_PARAMETERS_EXTENSION,
            CaptureTarget.INSTANCED: DRAW_PARAMETERS_EXTENSION + LAYER_EXTENSION}.get(target, ())
