"""Render and bake options shared by the CLI, the library and the service, validated in one place."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Literal, get_args

from .errors import BadOption, TooLarge

# Each choice is a Literal type (the service's request schemas use it) and the tuple of its values.
ReflectionMode = Literal["none", "sky", "probes", "parallax"]
REFLECTION_MODES: tuple[str, ...] = get_args(ReflectionMode)
PROBE_MODES = ("probes", "parallax")  # the reflection modes that read probes
LightingMode = Literal["lights", "lights+probes"]
LIGHTING_MODES: tuple[str, ...] = get_args(LightingMode)
CaptureStrategy = Literal["gs", "instanced", "multipass"]  # capture/cube.py
CAPTURE_STRATEGIES: tuple[str, ...] = get_args(CaptureStrategy)
Strategy = Literal[CaptureStrategy, "auto"]  # auto: the fastest, measured per scene
STRATEGIES: tuple[str, ...] = get_args(Strategy)
Tonemap = Literal["none", "aces", "reinhard"]
TONEMAPS: tuple[str, ...] = get_args(Tonemap)
DebugViewName = Literal["boxes", "weights", "coverage"]
DEBUG_VIEWS: tuple[str, ...] = get_args(DebugViewName)
Layout = Literal["faces", "cube", "latlong", "cross"]
LAYOUTS: tuple[str, ...] = get_args(Layout)
BakeFormat = Literal["exr", "png"]
BAKE_FORMATS: tuple[str, ...] = get_args(BakeFormat)
Preset = Literal["raw", "three", "blender", "godot", "unity", "unreal", "filament", "gltf"]  # SPEC §4 engine presets; conventions in cubemap/presets.py
PRESETS: tuple[str, ...] = get_args(Preset)
BAKE_TONEMAP: Tonemap = "none"  # SPEC §4: a bake's PNGs are sRGB radiance, no tone map unless asked
FallbackLight = Literal["auto", "none"]  # SPEC §2: auto lights a stage that has no UsdLux light
FALLBACK_LIGHTS: tuple[str, ...] = get_args(FallbackLight)
Conform = Literal["fit", "crop", "horizontal", "vertical"]  # CameraUtil's conform policies (SPEC §2)
CONFORMS: tuple[str, ...] = get_args(Conform)
Purpose = Literal["default", "render", "proxy", "guide"]  # UsdGeom purposes, in this order in options
PURPOSES: tuple[str, ...] = get_args(Purpose)
DEFAULT_PURPOSES: tuple[Purpose, ...] = ("default", "render")  # SPEC §2: final quality

MAX_IMAGE_SIDE = 16384  # hard ceiling; the service configures a lower one
MAX_BOUNCES = 4
MAX_EXPOSURE_EV = 64  # |exposure|: 2^64 keeps any half-float radiance finite in float32


def _choice(name: str, value, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise BadOption(f"{name} must be one of {', '.join(allowed)} (got {value!r})")


def _int_range(name: str, value, low: int, high: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise BadOption(f"{name} must be an integer (got {value!r})")
    if not low <= value <= high:
        raise BadOption(f"{name} must be between {low} and {high} (got {value})")


def check_image_size(width: int | None, height: int | None, max_width: int, max_height: int) -> None:
    """TooLarge when a side is over its limit (a side left out: None)."""
    if (width or 0) > max_width or (height or 0) > max_height:
        raise TooLarge(f"image {width}×{height} is larger than the limit {max_width}×{max_height}")


def check_purposes(value) -> tuple[str, ...]:
    """A non-empty list of UsdGeom purposes, in PURPOSES order without repeats."""
    if isinstance(value, str) or not isinstance(value, (list, tuple)) or not value:
        raise BadOption(f"purposes must be a non-empty list of {', '.join(PURPOSES)} (got {value!r})")
    for purpose in value:
        _choice("purposes", purpose, PURPOSES)
    return tuple(p for p in PURPOSES if p in value)


def check_exposure(value) -> float:
    """An exposure in EV: a finite number within +-MAX_EXPOSURE_EV."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise BadOption(f"exposure must be a finite number (got {value!r})")
    if abs(value) > MAX_EXPOSURE_EV:
        raise BadOption(f"exposure must be between {-MAX_EXPOSURE_EV} and {MAX_EXPOSURE_EV} EV (got {value:g})")
    return float(value)


def check_time(value) -> float | None:
    """A time code: None (the stage's start) or a finite number."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise BadOption(f"time must be a number (got {value!r})")
    if not math.isfinite(value):
        raise BadOption(f"time must be finite (got {value})")
    return float(value)


@dataclass
class RenderOptions:
    time: float | None = None  # None: the stage's startTimeCode
    camera: str | None = None  # None: the first camera, or a default framing the bounds
    width: int | None = None  # None: from the height and the camera's aspect (neither: 1280 x 720)
    height: int | None = None
    reflections: str = "parallax"
    lighting: str = "lights"
    bounces: int = 1
    probe_size: int | None = None  # overrides probe:resolution for every probe
    strategy: str = "auto"
    exposure: float = 0.0  # EV, PNG only: pixel * 2^exposure before the tonemap
    tonemap: str = "aces"
    debug: str | None = None
    msaa: int = 4
    fallback_light: str = "auto"
    conform: str = "fit"
    purposes: tuple[str, ...] = DEFAULT_PURPOSES  # the UsdGeom purposes drawn

    def validate(self, max_side: int = MAX_IMAGE_SIDE, max_probe_size: int = 4096) -> RenderOptions:
        self.time = check_time(self.time)
        for name in ("width", "height"):
            if getattr(self, name) is not None:
                _int_range(name, getattr(self, name), 1, max_side)
        _choice("conform", self.conform, CONFORMS)
        _choice("reflections", self.reflections, REFLECTION_MODES)
        _choice("lighting", self.lighting, LIGHTING_MODES)
        _int_range("bounces", self.bounces, 1, MAX_BOUNCES)
        if self.probe_size is not None:
            _int_range("probe_size", self.probe_size, 1, max_probe_size)
        _choice("strategy", self.strategy, STRATEGIES)
        self.exposure = check_exposure(self.exposure)
        _choice("tonemap", self.tonemap, TONEMAPS)
        if self.debug is not None:
            _choice("debug", self.debug, DEBUG_VIEWS)
        _choice("fallback_light", self.fallback_light, FALLBACK_LIGHTS)
        self.purposes = check_purposes(self.purposes)
        if self.msaa not in (1, 2, 4, 8):
            raise BadOption(f"msaa must be 1, 2, 4 or 8 (got {self.msaa!r})")
        return self

    def as_dict(self) -> dict:
        """JSON values: purposes as a list."""
        return {**asdict(self), "purposes": list(self.purposes)}


@dataclass
class BakeOptions:
    probe: str | None = None  # a probe prim path, or
    position: tuple[float, float, float] | None = None  # a capture position in stage coordinates
    time: float | None = None
    size: int | None = None  # face size; default probe:resolution (256 for a position)
    layout: str = "faces"
    format: str = "exr"
    mips: bool = False
    strategy: str = "auto"
    float32: bool = False  # EXR pixel type: half by default
    preset: str = "raw"  # engine files written beside the raw faces (cubemap/presets.py)
    exposure: float = 0.0  # EV, PNG files only: radiance * 2^exposure before the tonemap and sRGB
    tonemap: str = BAKE_TONEMAP  # PNG files only
    render: RenderOptions = field(default_factory=RenderOptions)  # reflections/bounces/lighting

    def validate(self, max_size: int = 4096) -> BakeOptions:
        if (self.probe is None) == (self.position is None):
            raise BadOption("give exactly one of probe or position")
        if self.position is not None:
            pos = tuple(self.position)
            if len(pos) != 3 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in pos):
                raise BadOption(f"position must be three finite numbers X,Y,Z (got {self.position!r})")
            x, y, z = pos
            self.position = (float(x), float(y), float(z))
        self.time = check_time(self.time)
        if self.size is not None:
            _int_range("size", self.size, 1, max_size)
        _choice("layout", self.layout, LAYOUTS)
        _choice("format", self.format, BAKE_FORMATS)
        if self.format == "png" and self.layout in ("cube", "latlong"):
            raise BadOption(f"layout {self.layout} is EXR only")
        _choice("strategy", self.strategy, STRATEGIES)
        _choice("preset", self.preset, PRESETS)
        self.exposure = check_exposure(self.exposure)
        _choice("tonemap", self.tonemap, TONEMAPS)
        self.render.time = self.time
        self.render.strategy = self.strategy
        self.render.validate()
        return self

    def as_dict(self) -> dict:
        d = asdict(self)
        render = self.render.as_dict()
        d["render"] = {k: render[k] for k in ("reflections", "lighting", "bounces", "fallback_light", "purposes")}
        return d
