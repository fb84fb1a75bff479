"""Request and response models of the HTTP API (snake_case option names of SPEC §6).
JSON bodies are strict (no string → number coercion) and refuse unknown fields; query strings are
parsed from text but refuse unknown parameters too."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from renderer.options import (
    BAKE_TONEMAP,
    DEFAULT_PURPOSES,
    MAX_BOUNCES,
    MAX_EXPOSURE_EV,
    BakeFormat,
    Conform,
    DebugViewName as DebugView,
    FallbackLight,
    Layout,
    LightingMode as Lighting,
    Preset,
    Purpose,
    ReflectionMode as Reflections,
    Strategy as Strategy,
    Tonemap,
)

FrameFormat = Literal["png", "exr"]
FaceName = Literal["px", "nx", "py", "ny", "pz", "nz"]
CONFORM_HELP = "how the camera's aperture meets the image's aspect: fit shows all of it (CameraUtil's policies)"
FALLBACK_LIGHT_HELP = "auto: a stage with no light gets a camera light and a neutral environment; none: unlit"
PURPOSES_HELP = "the UsdGeom purposes drawn (in a query string: one purposes= per purpose)"
PRESET_HELP = ("also write what an engine loads with no fix-up (three, blender, godot, unity, unreal, filament, gltf); "
               "raw: the SPEC §4 files only")
BAKE_EXPOSURE_HELP = "EV, PNG files only: radiance · 2^exposure before the tonemap and sRGB"
# Published in the schema (the viewer reads it); the renderer's check_exposure refuses the rest (bad_option).
EXPOSURE_RANGE: dict = {"minimum": -MAX_EXPOSURE_EV, "maximum": MAX_EXPOSURE_EV}
BAKE_TONEMAP_HELP = "PNG files only; default none (sRGB-encoded radiance, clamped)"


class RenderParameters(BaseModel):
    """The render options (SPEC §5 `render`), shared by POST /v1/render and the cacheable GET."""

    model_config = ConfigDict(extra="forbid")

    time: float | None = Field(None, description="time code; default the stage's startTimeCode", examples=[12.0])
    camera: str | None = Field(None, description="camera prim path; default the first camera", examples=["/World/Camera"])
    width: int | None = Field(None, ge=1, description="pixels (the server's max_width applies: 413 above it); "
                                                     "default 1280, or from the height and the camera's aspect")
    height: int | None = Field(None, ge=1, description="pixels (the server's max_height applies: 413 above it); "
                                                      "default 720, or from the width and the camera's aspect")
    reflections: Reflections = "parallax"
    lighting: Lighting = "lights"
    bounces: int = Field(1, ge=1, le=MAX_BOUNCES, description="probe capture rounds before the frame")
    probe_size: int | None = Field(None, ge=1, description="face size for every probe (max_probe_size applies)")
    strategy: Strategy = "auto"
    exposure: float = Field(0.0, json_schema_extra=EXPOSURE_RANGE,
                            description="EV, PNG only: pixel · 2^exposure before the tonemap")
    tonemap: Tonemap = Field("aces", description="PNG only; EXR is linear radiance")
    debug: DebugView | None = Field(None, description="a debug view instead of the shaded frame")
    fallback_light: FallbackLight = Field("auto", description=FALLBACK_LIGHT_HELP)
    conform: Conform = Field("fit", description=CONFORM_HELP)
    purposes: list[Purpose] = Field(list(DEFAULT_PURPOSES), min_length=1, description=PURPOSES_HELP)


class RenderRequest(RenderParameters):
    model_config = ConfigDict(extra="forbid", strict=True, json_schema_extra={"examples": [
        {"scene": "mirror_room", "format": "png", "width": 640, "height": 360, "time": 0, "reflections": "parallax"},
    ]})

    scene: str = Field(description="a bundled scene's file stem or an uploaded scene's id", examples=["mirror_room"])
    format: FrameFormat = Field("png", description="png (tone-mapped sRGB 8-bit) or exr (linear half RGBA)")


class FrameQuery(RenderParameters):
    """Query string of GET /v1/scenes/{scene}/frame.{png,exr}."""


class BakeRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, json_schema_extra={"examples": [
        {"scene": "cubemap_markers", "position": [0, 1, 0], "size": 64, "layout": "faces", "format": "exr"},
        {"scene": "mirror_room", "probe": "/World/RoomProbe", "size": 128, "layout": "cross", "mips": True},
    ]})

    scene: str = Field(description="a bundled scene's file stem or an uploaded scene's id")
    probe: str | None = Field(None, description="a probe prim path (exactly one of probe or position)")
    position: list[float] | None = Field(None, min_length=3, max_length=3, description="capture position X, Y, Z in stage coordinates")
    time: float | None = None
    size: int | None = Field(None, ge=1, description="face size; default probe:resolution (256 for a position)")
    layout: Layout = "faces"
    format: BakeFormat = "exr"
    mips: bool = Field(False, description="also write the GGX-prefiltered mip chain")
    strategy: Strategy = "auto"
    float32: bool = Field(False, description="EXR pixel type float instead of half")
    preset: Preset = Field("raw", description=PRESET_HELP)
    exposure: float = Field(0.0, json_schema_extra=EXPOSURE_RANGE, description=BAKE_EXPOSURE_HELP)
    tonemap: Tonemap = Field(BAKE_TONEMAP, description=BAKE_TONEMAP_HELP)
    reflections: Reflections = "parallax"
    lighting: Lighting = "lights"
    bounces: int = Field(1, ge=1, le=MAX_BOUNCES)
    fallback_light: FallbackLight = Field("auto", description=FALLBACK_LIGHT_HELP)
    conform: Conform = Field("fit", description="the camera a frame would use, for the fallback camera light")
    purposes: list[Purpose] = Field(list(DEFAULT_PURPOSES), min_length=1, description=PURPOSES_HELP)


# ---- responses -----------------------------------------------------------------------------------


class LightInfo(BaseModel):
    model_config = ConfigDict(extra="allow")
    path: str
    type: str


class ProbeInfo(BaseModel):
    model_config = ConfigDict(extra="allow")
    path: str
    position: list[float]
    box_min: list[float] | None = None
    box_max: list[float] | None = None
    resolution: int | None = None
    automatic: bool = False


class WarningInfo(BaseModel):
    """SPEC §2: a prim, input or value the loader skipped or approximated."""

    prim: str = Field(examples=["/World/Mesh"])
    feature: str = Field(examples=["subdivision"])
    detail: str = Field(examples=["catmullClark drawn as its cage"])


class SceneInfo(BaseModel):
    """What `python -m renderer info` prints."""

    model_config = ConfigDict(extra="allow")
    time_range: list[float] | None = Field(None, examples=[[0, 120]])
    fps: float | None = Field(None, examples=[24])
    up_axis: str | None = Field(None, examples=["Y"])
    cameras: list[str] = Field(default_factory=list, examples=[["/World/Camera"]])
    lights: list[LightInfo] = Field(default_factory=list)
    probes: list[ProbeInfo] = Field(default_factory=list)
    reflective: list[str] = Field(default_factory=list, examples=[["/World/MirrorSphere"]])
    triangles: int | None = Field(None, examples=[4096])
    warnings: list[WarningInfo] = Field(default_factory=list, description="what the loader skipped or approximated")
    fallback_light: bool | None = Field(None, description="whether renders add the fallback lights (the stage has no light)")


class SceneEntry(SceneInfo):
    id: str = Field(description="what `scene` fields and paths take", examples=["mirror_room"])
    source: Literal["bundled", "uploaded"]
    name: str | None = Field(None, description="an upload's file name as sent (its base name; never a path)",
                             examples=["room.zip"])
    error: dict | None = Field(None, description="set instead of the info when the scene fails to open")


class SceneList(BaseModel):
    scenes: list[SceneEntry]


class BakeUrls(BaseModel):
    manifest: str = Field(examples=["/v1/bakes/0123456789abcdef0123456789abcdef/manifest.json"])
    zip: str = Field(examples=["/v1/bakes/0123456789abcdef0123456789abcdef.zip"])
    files: dict[str, str] = Field(description="every file of the bake → its URL")
    faces: dict[str, str] = Field(description="px…nz → the face's EXR URL (EXR bakes)")


class BakeManifest(BaseModel):
    """The bake's manifest.json (SPEC §4) with the bake's `id` and a URL per file."""

    model_config = ConfigDict(extra="allow")
    id: str = Field(examples=["0123456789abcdef0123456789abcdef"])
    files: list[str] = Field(examples=[["px.exr", "nx.exr", "py.exr", "ny.exr", "pz.exr", "nz.exr"]])
    urls: BakeUrls


class BakeSummary(BaseModel):
    id: str
    created: str = Field(description="UTC, ISO 8601", examples=["2025-01-01T12:00:00Z"])
    scene: str | None = None
    probe: str | None = None
    layout: str | None = None
    face_size: int | None = None
    files: list[str]
    manifest_url: str


class BakeList(BaseModel):
    bakes: list[BakeSummary]


class UploadAnswer(SceneEntry):
    created: bool = Field(description="false when the same file was uploaded before (status 200 instead of 201)")


class PhaseSummary(BaseModel):
    count: int = Field(description="samples in the rolling window")
    total: int = Field(description="samples since the server started")
    mean: float | None
    p50: float | None
    p95: float | None
    p99: float | None


class WorkerState(BaseModel):
    index: int
    state: Literal["starting", "ready", "busy", "backoff", "stopped"]
    pid: int | None
    device: int | None
    gl_renderer: str | None
    restarts: int
    deaths: int
    last_error: str | None
    gl_objects: int | None = Field(None, description="live GL objects in the worker after its last job")
    scene_cache_bytes: int | None = Field(None, description="GPU bytes of the scenes the worker keeps loaded")
    scenes_cached: int | None = Field(None, description="scenes the worker keeps loaded")


class StatsAnswer(BaseModel):
    window: int
    unit: Literal["ms"]
    phases: dict[str, PhaseSummary | dict[str, PhaseSummary]] = Field(
        description="queue_wait, load, animate, capture (per strategy), shade, readback, encode, frame, bake…")
    gl: dict[str, str | None]
    queue: dict[str, int]
    workers: list[WorkerState]


class HealthAnswer(BaseModel):
    status: Literal["ok"]


class ReadyAnswer(BaseModel):
    ready: bool
    draining: bool
    gl_renderer: str | None
    gl_vendor: str | None
    workers: list[WorkerState]
