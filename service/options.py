"""What a request asks the renderer for: request fields → validated RenderOptions and BakeOptions,
within this server's limits (413 over them, 400 for bad options). Used by the frame, bake and job
routes alike."""

from __future__ import annotations

from renderer.options import BakeOptions, RenderOptions, check_image_size

from .errors import ApiError
from .schemas import BakeRequest, RenderParameters
from .settings import Settings


def render_options(params: RenderParameters, settings: Settings) -> RenderOptions:
    """Request fields → validated RenderOptions, with the server's limits: 413 for sizes over them (a side
    left to the camera's aspect is checked by the worker, which knows the camera)."""
    check_image_size(params.width, params.height, settings.max_width, settings.max_height)
    if params.probe_size is not None and params.probe_size > settings.max_probe_size:
        raise ApiError(413, f"probe_size {params.probe_size} is larger than the limit {settings.max_probe_size}")
    if params.bounces > settings.max_bounces:
        raise ApiError(400, f"bounces must be between 1 and {settings.max_bounces} on this server (got {params.bounces})",
                       code="bad_option")
    fields = params.model_dump(include=set(RenderParameters.model_fields))
    return RenderOptions(**fields).validate(max_side=max(settings.max_width, settings.max_height),
                                            max_probe_size=settings.max_probe_size)


def bake_options(body: BakeRequest, settings: Settings) -> BakeOptions:
    if body.size is not None and body.size > settings.max_probe_size:
        raise ApiError(413, f"size {body.size} is larger than the limit {settings.max_probe_size}")
    if body.bounces > settings.max_bounces:
        raise ApiError(400, f"bounces must be between 1 and {settings.max_bounces} on this server (got {body.bounces})",
                       code="bad_option")
    render = RenderOptions(reflections=body.reflections, lighting=body.lighting, bounces=body.bounces,
                           fallback_light=body.fallback_light, conform=body.conform, purposes=tuple(body.purposes))
    position = None
    if body.position is not None:
        x, y, z = body.position  # the schema takes exactly three
        position = (x, y, z)
    options = BakeOptions(probe=body.probe, position=position,
                          time=body.time, size=body.size, layout=body.layout, format=body.format, mips=body.mips,
                          strategy=body.strategy, float32=body.float32, preset=body.preset, exposure=body.exposure,
                          tonemap=body.tonemap, render=render)
    return options.validate(max_size=settings.max_probe_size)
