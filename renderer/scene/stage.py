"""open_scene / StageScene: open a USD stage once, with its diagnostics collected, its assets
confined to the scene folder, and evaluate it at any time code into a SceneFrame."""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import asdict
from typing import Any

import numpy as np
from pxr import Pcp, Sdf, Tf, Usd, UsdGeom, UsdUtils

from ..errors import InvalidScene, NotFound
from ..options import DEFAULT_PURPOSES, check_time
from .assets import TextureCatalog, anchored, authored_assets, confine, inside, outer_file
from .cache import SceneCache, content_key, file_digest
from .frame import FrameBuilder, GeometryStore
from .lights import dome_texture, is_light, light_type
from .materials import MaterialReader
from .materialx import NetworkReader, document_file, translate_documents
from .probes import probe_info
from .traversal import StageScanner
from .types import SceneFrame, Warnings
from .xform import stage_to_world_matrix

# Tf diagnostic delegates see every thread's diagnostics: stages open one at a time
_OPEN_LOCK = threading.Lock()
# "Error in 'Func' at line N in file F : 'message'" entries of a Tf.ErrorException (messages may span lines)
_TF_ERROR = re.compile(r"Error in '[^']*' at line \d+ in file [^:]*: '(.*?)'(?=\s*Error in '|\s*$)", re.DOTALL)
_INTERNAL_NAMESPACE = re.compile(r"pxrInternal_v\w+?__pxrReserved__::")
# USD's trailing context and anonymous layer names carry in-memory addresses: different on every run
_STAGE_CONTEXT = re.compile(r"\s*\(instantiating stage on stage @[^)]*\)\s*$")
_ANONYMOUS_LAYER = re.compile(r"anon:0x[0-9a-f]+:")
_ASSET_TYPES = (Sdf.ValueTypeNames.Asset, Sdf.ValueTypeNames.AssetArray)
MAX_ERROR_LINES = 20
MAX_ERROR_CHARS = 500
FRAMES_KEPT = 4  # evaluations kept per stage: frames at a held time code evaluate once


class ProblemList(list):
    """USD's diagnostic lines in the order they arose, each kept once."""

    def __init__(self):
        super().__init__()
        self._seen: set[str] = set()

    def append(self, line: str) -> None:
        if line not in self._seen:
            self._seen.add(line)
            super().append(line)


def _text(source: object, read: Callable[[Any], str] = str) -> str:
    """`read(source)`, a USD message as text. USD quotes the file's bytes in its messages, and
    reading one that is not valid UTF-8 raises: such bytes are replaced."""
    try:
        return read(source)
    except UnicodeDecodeError as undecodable:
        return undecodable.object.decode("utf-8", "replace")


def _tf_error_text(error: Exception) -> str:
    """The text of a Tf.ErrorException's first MAX_ERROR_LINES errors, one per line."""
    return "\n".join(_text(part) for part in error.args[:MAX_ERROR_LINES])


def _tf_error_lines(error: Exception) -> list[str]:
    """The first MAX_ERROR_LINES errors, each cut to MAX_ERROR_CHARS: a mangled file can make USD
    raise thousands of errors quoting the file (a 350 kB one took 11 s to split here)."""
    text = _tf_error_text(error)
    lines = []
    for match in _TF_ERROR.finditer(text):
        lines.append(_INTERNAL_NAMESPACE.sub("", " ".join(match.group(1)[:MAX_ERROR_CHARS].split())))
        if len(lines) == MAX_ERROR_LINES:
            break
    return lines or [_INTERNAL_NAMESPACE.sub("", " ".join(text[:MAX_ERROR_CHARS].split()))]


def _diagnostic_lines(delegate: UsdUtils.CoalescingDiagnosticDelegate) -> list[str]:
    return [_ANONYMOUS_LAYER.sub("anon:", _STAGE_CONTEXT.sub("", _text(d, lambda diagnostic: diagnostic.commentary)))
            for d in delegate.TakeUncoalescedDiagnostics()]


def open_scene(
    path: str,
    *,
    asset_root: str | None = None,
    max_texture_size: int = 8192,
    max_triangles: int | None = None,
    cache: SceneCache | None = None,
) -> StageScene:
    """Open a USD scene. NotFound: no such file. InvalidScene: unreadable, or an asset (layer,
    texture) outside `asset_root`, or a texture over `max_texture_size` texels a side.
    TooLarge: over `max_triangles` triangles at the start time. With `cache`, the static geometry
    at the start time comes from the entry of the stage's layers when there is one (and goes
    into it when not)."""
    return StageScene(path, asset_root=asset_root, max_texture_size=max_texture_size, max_triangles=max_triangles,
                      cache=cache)


class StageScene:
    """One opened stage. evaluate() is cheap for static content: geometry, materials and the
    stage walk are kept between calls. Not thread-safe: one caller at a time."""

    def __init__(self, path: str, *, asset_root: str | None, max_texture_size: int, max_triangles: int | None,
                 cache: SceneCache | None = None):
        self.path = os.path.abspath(path)
        self.cache = cache
        self.problems: list[str] = ProblemList()
        self.warnings = Warnings()  # SPEC §2: what the loader skipped or approximated, growing as times are evaluated
        self.asset_root = asset_root
        self.missing_assets: list[str] = []  # "layer L: path not found", when confined to asset_root
        self.max_triangles = max_triangles
        if not os.path.isfile(self.path):
            raise NotFound(f"scene file {path} not found")
        confine(self.path, asset_root, "scene file")
        with _OPEN_LOCK:
            delegate = UsdUtils.CoalescingDiagnosticDelegate()
            try:
                self._load(max_texture_size)
            except InvalidScene as error:
                error.problems.extend(_diagnostic_lines(delegate))
                raise
            finally:
                for line in _diagnostic_lines(delegate):
                    self.problems.append(line)
                del delegate  # unregisters it, even while a traceback holds this frame

    def _load(self, max_texture_size: int) -> None:
        self._stage = self._open()
        with self._unreadable_values():
            self._scan(max_texture_size)

    @contextlib.contextmanager
    def _unreadable_values(self):
        """A crate file reads its values when they are first asked for: a corrupt one raises then,
        in the walk or at some time code. That is an unreadable scene (InvalidScene), not a failure."""
        try:
            yield
        except Tf.ErrorException as error:
            lines = _tf_error_lines(error)
            raise InvalidScene(f"unreadable USD {self.path}: {lines[0]}", problems=lines) from None

    def _scan(self, max_texture_size: int) -> None:
        self._check_confined()
        self._note_composition_errors()
        self.up_axis = self._read_up_axis()
        self.stage_to_world = stage_to_world_matrix(self.up_axis)
        self._textures = TextureCatalog(self.asset_root, max_texture_size, self.warnings)
        self._materials = MaterialReader(self._textures, self.warnings, NetworkReader(self._textures, self.warnings))
        self._geometries = GeometryStore(self.warnings, self.max_triangles)
        self._top = StageScanner(self._materials, self.warnings).scan(self._stage.GetPseudoRoot())
        # any UsdLux light, rendered or not, turns SPEC §2's fallback lighting off
        self.has_lights = any(is_light(prim) for prim in self._stage.Traverse(Usd.TraverseInstanceProxies()))
        self._check_textures()
        self._frames: OrderedDict[tuple, SceneFrame] = OrderedDict()  # the last FRAMES_KEPT evaluations
        key = self._geometry_key() if self.cache is not None else ""
        cached = self.cache.get(key) if self.cache is not None else None
        if cached is not None:
            try:
                self._geometries.preload(cached)
            except (KeyError, ValueError, TypeError) as error:
                assert self.cache is not None
                self.cache.discard(key, f"{type(error).__name__}: {error}")
                cached = None
        self._default_frame = self.evaluate(None)
        if self.cache is not None and cached is None:
            self.cache.put(key, self._geometries.export())

    def _geometry_key(self) -> str:
        """The cache key of the static geometry: the contents of every layer the stage composed
        (a package's file for its layers; an anonymous layer's text) and the triangle limit."""
        digests: dict[str, str] = {}
        layers = []
        for layer in self._stage.GetUsedLayers():
            file = outer_file(layer.realPath) if layer.realPath else ""
            if layer.anonymous:  # named anew by every process: its text only
                layers.append(f"anonymous\0{hashlib.sha256(layer.ExportToString().encode()).hexdigest()}")
            elif layer.dirty or not os.path.isfile(file):  # made or rewritten in memory (materialx.py)
                layers.append(f"{layer.identifier}\0{hashlib.sha256(layer.ExportToString().encode()).hexdigest()}")
            else:
                digest = digests.get(file) or digests.setdefault(file, file_digest(file))
                layers.append(f"{layer.identifier}\0{digest}")
        return content_key("geometry", [f"max_triangles={self.max_triangles}", *sorted(layers)])

    def _check_textures(self) -> None:
        """Read every bound material and dome light once, hidden ones included, so that a texture
        is refused (outside the folder, too large) at open and never in the middle of a sequence."""
        start = Usd.TimeCode(self.time_range[0])
        for gprim in self._top.all_gprims():
            if gprim.material is not None:
                self._materials.read(gprim.material, start)
        for prim in self._top.lights:
            if light_type(prim) == "dome":
                dome_texture(prim, start, self._textures)

    # -- opening ---------------------------------------------------------------------------------

    def _open(self) -> Usd.Stage:
        try:
            # the layers naming .mtlx documents, edited to name their translations, and those: held with the stage
            self._mtlx_layers = translate_documents(self.path, self.asset_root, self.warnings)
            stage = Usd.Stage.Open(self.path, Usd.Stage.LoadAll)
        except Tf.ErrorException as error:
            lines = _tf_error_lines(error)
            raise InvalidScene(f"unreadable USD {self.path}: {lines[0]}", problems=lines) from None
        if stage is None:
            raise InvalidScene(f"unreadable USD {self.path}")
        return stage

    def _check_confined(self) -> None:
        """Every layer the stage composed (sublayers, references, payloads, clips), every layer one
        of them names whether or not it could be opened, and every asset path authored on any prim
        must lie inside asset_root. Those that name no file are kept in missing_assets."""
        root = self.asset_root
        if root is None:
            return
        for layer in self._stage.GetUsedLayers():
            if not layer.anonymous:
                confine(layer.realPath or layer.identifier, self.asset_root, "layer")
                for named in filter(None, layer.GetCompositionAssetDependencies()):
                    self._check_asset(root, anchored(layer, named), named, f"layer {layer.identifier}")
        everything = Usd.TraverseInstanceProxies(Usd.PrimAllPrimsPredicate)
        for prim in Usd.PrimRange.Stage(self._stage, everything):
            for attr in prim.GetAttributes():
                if attr.GetTypeName() in _ASSET_TYPES:
                    for time in [Usd.TimeCode.Default()] + [Usd.TimeCode(t) for t in attr.GetTimeSamples()]:
                        for path, written, layer_name in authored_assets(attr, time):
                            self._check_asset(root, path, written, f"asset {attr.GetPath()} in {layer_name}")

    def _check_asset(self, root: str, path: str, written: str, where: str) -> None:
        """`path` (`written` where `where` says) is inside `root`, else InvalidScene; missing_assets
        gains it when it names no file."""
        if not inside(path, root):
            raise InvalidScene(f"{where}: {written} is outside the scene folder",
                               problems=[f"{where}: {written} is outside the scene folder"])
        missing = f"{where}: {written} not found"
        if "<UDIM>" not in path and not os.path.isfile(outer_file(document_file(path))) and missing not in self.missing_assets:
            self.missing_assets.append(missing)

    def require_assets(self) -> None:
        """InvalidScene when an asset path names no file (an upload must be complete)."""
        if self.missing_assets:
            raise InvalidScene(f"{len(self.missing_assets)} asset path(s) name no file: {self.missing_assets[0]}",
                               problems=list(self.missing_assets))

    def _note_composition_errors(self) -> None:
        """A reference, payload or sublayer USD could not compose (a missing file, a cycle): a
        warning on the prim that introduced it."""
        for error in self._stage.GetCompositionErrors():
            feature = "asset" if isinstance(error, Pcp.ErrorInvalidAssetPath) else "composition"
            self.warnings.add(error.rootSite.path, feature, _ANONYMOUS_LAYER.sub("anon:", _text(error)))

    def _read_up_axis(self) -> str:
        axis = str(UsdGeom.GetStageUpAxis(self._stage))
        if axis not in ("Y", "Z"):
            self.warnings.add("/", "up-axis", f"upAxis {axis!r} is neither Y nor Z; Y used")
            return "Y"
        return axis

    # -- stage metadata --------------------------------------------------------------------------

    @property
    def time_range(self) -> tuple[float, float]:
        """(startTimeCode, endTimeCode); (0, 0) when unauthored."""
        return float(self._stage.GetStartTimeCode()), float(self._stage.GetEndTimeCode())

    @property
    def fps(self) -> float:
        return float(self._stage.GetTimeCodesPerSecond())

    @property
    def meters_per_unit(self) -> float:
        return float(UsdGeom.GetStageMetersPerUnit(self._stage))

    # -- evaluation ------------------------------------------------------------------------------

    def evaluate(self, time: float | None = None, purposes: tuple[str, ...] = DEFAULT_PURPOSES) -> SceneFrame:
        """The scene at a time code (None: startTimeCode), drawing the gprims of `purposes`. A time
        outside an authored [start, end] gives USD's held values and time_held=True. NaN/inf: BadOption."""
        time = check_time(time)
        start, end = self.time_range
        if time is None:
            time = start
        key = (float(time), tuple(purposes))
        if key in self._frames:  # the stage is read-only: a time code evaluates to one frame
            self._frames.move_to_end(key)
            return self._frames[key]
        time_held = self._stage.HasAuthoredTimeCodeRange() and not start <= time <= end
        builder = FrameBuilder(
            time,
            self.stage_to_world,
            self.up_axis,
            self._geometries,
            self._materials,
            self._textures,
            self.warnings,
            self.max_triangles,
            purposes,
        )
        with self._unreadable_values():
            frame = builder.build(self._top, time_held)
        self._frames[key] = frame
        while len(self._frames) > FRAMES_KEPT:
            self._frames.popitem(last=False)
        return frame

    def uses_fallback_light(self, fallback_light: str) -> bool:
        """SPEC §2: the fallback lights are added when the option is `auto` and the stage has no light."""
        return fallback_light == "auto" and not self.has_lights

    def info(self, fallback_light: str = "auto", purposes: tuple[str, ...] = DEFAULT_PURPOSES) -> dict:
        """SPEC §5 `info`, positions and boxes in stage coordinates, at the start time."""
        frame = self._default_frame if purposes == DEFAULT_PURPOSES else self.evaluate(None, purposes)
        world_to_stage = np.linalg.inv(self.stage_to_world)
        shown = {light.path for light in frame.lights} | ({frame.sky.path} if frame.sky else set())
        lights = [{"path": str(p.GetPath()), "type": light_type(p)} for p in self._top.lights if str(p.GetPath()) in shown]
        return {
            "time_range": list(self.time_range),
            "fps": self.fps,
            "up_axis": self.up_axis,
            "meters_per_unit": self.meters_per_unit,
            "cameras": list(frame.cameras),
            "lights": lights,
            "probes": [probe_info(p, world_to_stage) for p in frame.probes],
            "reflective": [item.path for item in frame.items if item.reflective],
            "triangles": frame.triangle_count,
            "warnings": [asdict(warning) for warning in self.warnings],
            "fallback_light": self.uses_fallback_light(fallback_light),
        }
