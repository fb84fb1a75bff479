"""RenderEngine: owns one EGL context and every GPU resource made on it; renders frames and bakes
probes of USD scenes. Not thread-safe: call it from the thread that created it."""

from __future__ import annotations

import functools
import os
import time
from collections import OrderedDict
from collections.abc import Generator
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

import numpy as np

from .bake import read_probe_levels, write_probe_bake
from .camera import camera_view, default_camera, frame_size
from .capture.cube import CubeCapture, program_variants
from .capture.prefilter import Prefilter
from .cubemap.presets import filament_level_count, filament_level_roughness
from .culling.lod import MAX_SAGITTA_TEXELS
from .engine_files import check_preset_tools
from .errors import NotFound
from .gl.constants import MAX_LIGHTS, MAX_POINT_SHADOWS
from .gl.context import check_gl, collect_garbage, count_live_gl_objects, create_gl_context
from .gl.timing import PhaseTimer, QueryPool, part
from .gpu_scene import GpuScene
from .gpu_skinning import SkinPrograms
from .options import DEFAULT_PURPOSES, MAX_IMAGE_SIDE, PROBE_MODES, BakeOptions, RenderOptions, check_image_size
from .passes.frame import FramePass
from .passes.point_shadow import PointShadow, PointShadowPass
from .passes.shadow import DistantShadowPass
from .passes.sky import SkyEnvironment, SkyPrograms
from .probes.selection import is_rough, probes_needing_mips, shading_probes
from .probes.system import ProbeSystem
from .scene.cache import DEFAULT_CACHE_BYTES, SceneCache
from .scene.lights import FALLBACK_SKY, camera_light
from .scene.stage import StageScene, open_scene
from .scene.types import ProbeDef, SceneFrame
from .shading.draws import CaptureDraw
from .shading.environment import DummyTextures, Environment, ShadowInfo
from .shading.lights import pack_lights
from .shading.programs import ForwardPrograms

DEFAULT_SCENE_CACHE_BYTES = 2 << 30
WARM_UP_SCENE = resources.files("renderer") / "scenes" / "warm_up.usda"  # a mirror sphere, floor, sun, sky


@dataclass
class FrameResult:
    image: np.ndarray  # (H, W, 4) float32 linear radiance, row 0 = top
    stats: dict
    frame: SceneFrame | None = None


@dataclass
class LoadedScene:
    """One scene's stage and everything this engine built for it."""

    stage: StageScene
    mtime: float
    gpu: GpuScene
    own_sky: SkyEnvironment  # the stage's DomeLight (black without one)
    probes: ProbeSystem
    auto_strategy: str | None = None
    auto_timings: dict = field(default_factory=dict)
    frame_index: int = 0
    fallback_sky: SkyEnvironment | None = None  # SPEC §2's neutral environment, made when first used
    fallback: bool = False  # whether the frame being rendered uses the fallback lights

    @property
    def sky(self) -> SkyEnvironment:
        if self.fallback:
            assert self.fallback_sky is not None  # made when the fallback was chosen
            return self.fallback_sky
        return self.own_sky

    @property
    def skies(self) -> list[SkyEnvironment]:
        return [self.own_sky] + ([self.fallback_sky] if self.fallback_sky is not None else [])

    @property
    def nbytes(self) -> int:
        return self.gpu.nbytes + sum(s.nbytes for s in self.skies) + sum(p.nbytes for p in self.probes.probes.values())

    def release(self) -> None:
        self.probes.release()
        for sky in self.skies:
            sky.release()
        self.gpu.release()


@dataclass
class FrameShadows:
    distant: ShadowInfo | None = None
    points: list[PointShadow] = field(default_factory=list)


def on_own_context(method):
    """Make the engine's context current before an engine method runs: a process may hold several
    engines, and GL calls go to whichever context was made current last. The context stays
    current afterwards (glcontext's exit does not restore an enclosing enter, so none is used)."""

    @functools.wraps(method)
    def run(self, *args, **kwargs):
        self.ctx.__enter__()
        return method(self, *args, **kwargs)

    return run


class RenderEngine:
    def __init__(self, device_index: int | None = None, scene_cache_bytes: int = DEFAULT_SCENE_CACHE_BYTES,
                 max_texture_size: int = 8192, max_triangles: int | None = None, max_width: int = MAX_IMAGE_SIDE,
                 max_height: int = MAX_IMAGE_SIDE, cache_dir: str | os.PathLike | None = None,
                 cache_bytes: int = DEFAULT_CACHE_BYTES):
        self.ctx = create_gl_context(device_index)
        # processed scenes on disk (scene/cache.py): a later process loads them warm
        self.cache = SceneCache(cache_dir, cache_bytes) if cache_dir is not None else None
        self.gl_renderer = self.ctx.info["GL_RENDERER"]
        self.gl_vendor = self.ctx.info["GL_VENDOR"]
        self.scene_cache_bytes = scene_cache_bytes
        self.max_texture_size = max_texture_size
        self.max_triangles = max_triangles
        self.max_width, self.max_height = max_width, max_height  # frame sides, given or from the camera's aspect
        self.dummy = DummyTextures(self.ctx)
        self.forward = ForwardPrograms(self.ctx)
        self.sky_programs = SkyPrograms(self.ctx)
        self.prefilter = Prefilter(self.ctx)
        self.capture = CubeCapture(self.ctx, self.forward, self.dummy)
        self.max_sagitta_pixels = MAX_SAGITTA_TEXELS  # frames' round gprims (culling/lod.py); 0: full detail
        self.shadow = DistantShadowPass(self.ctx, self.dummy)
        self.point_shadows = PointShadowPass(self.ctx, self.capture)
        self.frame_pass = FramePass(self.ctx, self.forward, self.dummy, max_triangles)
        self.skinning = SkinPrograms(self.ctx)  # every scene's skinning compute shaders
        self.queries = QueryPool(self.ctx)
        self.scenes: OrderedDict[str, LoadedScene] = OrderedDict()
        check_gl(self.ctx, "engine start-up")

    # -- scenes ---------------------------------------------------------------------------------

    @on_own_context
    def load(self, scene_path: str, asset_root: str | None = None) -> LoadedScene:
        """The cached scene, (re)loaded when new or changed on disk; least recently used first out."""
        path = str(Path(scene_path).resolve())
        try:
            mtime = os.stat(path).st_mtime
        except OSError:
            raise NotFound(f"scene file not found: {scene_path}") from None
        loaded = self.scenes.get(path)
        if loaded is not None and loaded.mtime == mtime:
            self.scenes.move_to_end(path)
            return loaded
        if loaded is not None:
            self.evict(path)
            del loaded  # the old stage, and with it its layers, must go before USD opens the file again
        stage = open_scene(path, asset_root=asset_root, max_texture_size=self.max_texture_size,
                           max_triangles=self.max_triangles, cache=self.cache)
        first = stage.evaluate(None)
        sky = SkyEnvironment(self.ctx, first.sky, self.sky_programs)
        probes = ProbeSystem(self.ctx, self.capture, self.prefilter, sky.faces)
        loaded = LoadedScene(stage, mtime, GpuScene(self.ctx, self.skinning, self.cache), sky, probes)
        self.scenes[path] = loaded
        self._enforce_cache_budget()
        check_gl(self.ctx, f"load {Path(path).name}")
        return loaded

    @on_own_context
    def info(self, scene_path: str, asset_root: str | None = None, fallback_light: str = "auto",
             purposes: tuple[str, ...] = DEFAULT_PURPOSES) -> dict:
        return self.load(scene_path, asset_root).stage.info(fallback_light, purposes)

    @on_own_context
    def evict(self, scene_path: str) -> None:
        path = str(Path(scene_path).resolve())
        loaded = self.scenes.pop(path, None)
        if loaded is not None:
            loaded.release()
            collect_garbage(self.ctx)

    def _enforce_cache_budget(self) -> None:
        """Least recently used scenes out while the loaded ones hold more than scene_cache_bytes; the
        most recent (the one in use) always stays."""
        while len(self.scenes) > 1 and sum(s.nbytes for s in self.scenes.values()) > self.scene_cache_bytes:
            self.evict(next(iter(self.scenes)))

    # -- frames ---------------------------------------------------------------------------------

    def render(self, scene_path: str, options: RenderOptions, asset_root: str | None = None) -> FrameResult:
        """One frame: a sequence of one, so every probe captures all of its faces."""
        return next(self.render_sequence(scene_path, [options.time], options, asset_root))

    def render_sequence(self, scene_path: str, times: list, options: RenderOptions,
                        asset_root: str | None = None) -> Generator[FrameResult, None, None]:
        """Frames at `times`, probe update schedules holding from frame to frame."""
        options.validate()
        load_start = time.perf_counter()
        loaded = self.load(scene_path, asset_root)
        load_ms = (time.perf_counter() - load_start) * 1e3
        for index, time_code in enumerate(times):
            loaded.frame_index = index
            self.ctx.__enter__()  # the consumer may have used another engine between frames
            result = self._render_frame(loaded, time_code, options, load_ms if index == 0 else 0.0)
            self._enforce_cache_budget()  # the scene grew as it drew (geometry, probes): older scenes make room
            yield result

    def _render_frame(self, loaded: LoadedScene, time_code, options: RenderOptions, load_ms: float) -> FrameResult:
        """One frame; wall_ms is its wall time from evaluation to readback, every millisecond of it
        in a phase (RENDER_PHASES) and, where a phase is split, in that phase's parts; frame_ms
        is wall_ms less `prepare`."""
        ctx = self.ctx
        timer = PhaseTimer(ctx, self.queries)
        timer.add("load", load_ms)
        start = time.perf_counter()
        with timer.phase("animate", split=True):
            with timer.phase("animate.evaluate", gl_pass=False):
                frame = loaded.stage.evaluate(time_code, options.purposes)
            with timer.phase("animate.sync"):
                loaded.gpu.upload(frame)
            with timer.phase("animate.skin"):
                loaded.gpu.pose(frame)
        with timer.phase("prepare", split=True):
            with timer.phase("prepare.camera", gl_pass=False):
                camera = self._camera(frame, options.camera)
                width, height = frame_size(camera, options.width, options.height)
                check_image_size(width, height, self.max_width, self.max_height)
                view = camera_view(camera, width, height, options.conform)
                frame = self._lit(loaded, frame, camera, options.fallback_light)
            with timer.phase("prepare.strategy"):
                captures = (options.reflections in PROBE_MODES and bool(frame.probes)) or bool(self._shadowed_lights(frame)[1])
                strategy = self._strategy(loaded, frame, options, captures)
            with timer.phase("prepare.programs"):
                self._prepare_programs(loaded, frame, options, strategy)
            with timer.phase("prepare.sky"):
                self._prefilter_sky_if_needed(loaded, frame, options.reflections)
        captured: dict[str, list[str]] = {}
        kept: dict[str, list[str]] = {}
        with timer.phase("capture", split=True):
            with timer.phase("capture.shadow_maps"):
                shadows = self._shadows(frame, loaded, strategy)
            if options.reflections in PROBE_MODES and frame.probes:
                captured = self._capture_probes(loaded, frame, options, strategy, shadows, timer=timer)
                kept = loaded.probes.kept
        with timer.phase("shade", split=True):
            target = self.frame_pass.render(frame, view, width, height, options, loaded.gpu,
                                            self._environment(loaded, frame, view.eye, shadows), loaded.sky,
                                            loaded.probes.bindings_for, self.max_sagitta_pixels, timer)
        with timer.phase("readback"):
            image = target.read()
        wall_ms = (time.perf_counter() - start) * 1e3
        gpu_ms = timer.finish()
        stats = {
            # SPEC §5: frame_ms without loading and compilation, so without prepare (once per scene)
            "frame_ms": round(wall_ms - timer.cpu_ms["prepare"], 3),
            "wall_ms": round(wall_ms, 3),
            "phases_ms": timer.phases(),
            "parts_ms": timer.parts(),
            "gpu_ms": {k: round(v, 3) for k, v in gpu_ms.items()},
            "strategy": strategy,
            "strategy_requested": options.strategy,
            "auto_strategy_ms": {k: round(v, 3) for k, v in loaded.auto_timings.items()},
            "gl_renderer": self.gl_renderer,
            "captured_faces": captured,
            "kept_faces": kept,  # of captured_faces, those whose capture would see what they hold
            "time": frame.time,
            "time_held": frame.time_held,
            "camera": camera.path,
            "fallback_light": loaded.fallback,
            "triangles": frame.triangle_count,
            "triangles_drawn": self.frame_pass.counts.triangles,
            "draws_occluded": self.frame_pass.occluded,
            "warnings": len(loaded.stage.warnings),
            "probes": len(loaded.probes.probes) if options.reflections in PROBE_MODES else 0,
            # GPU memory the textures and buffers need, bytes: probes (colour + depth cubes, mips)
            "gpu_bytes": {"scene": loaded.gpu.nbytes + loaded.sky.nbytes,
                          "probes": {path: gpu.nbytes for path, gpu in loaded.probes.probes.items()}},
        }
        self.forward.trim()  # between frames: no pass holds a program
        return FrameResult(image=image, stats=stats, frame=frame)

    def _lit(self, loaded: LoadedScene, frame: SceneFrame, camera, fallback_light: str) -> SceneFrame:
        """The frame with SPEC §2's fallback lights (a camera light along `camera`'s view and the
        neutral environment) when the stage has no light and `fallback_light` is auto; the sky
        that frames, captures and bakes of the scene use follows."""
        loaded.fallback = loaded.stage.uses_fallback_light(fallback_light)
        if loaded.fallback and loaded.fallback_sky is None:
            loaded.fallback_sky = SkyEnvironment(self.ctx, FALLBACK_SKY, self.sky_programs)
        loaded.probes.sky_faces = loaded.sky.faces
        if not loaded.fallback:
            return frame
        return replace(frame, lights=[camera_light(camera.world)], sky=FALLBACK_SKY)

    def _prefilter_sky_if_needed(self, loaded: LoadedScene, frame: SceneFrame, reflections: str, force: bool = False) -> None:
        """The sky's GGX mip chain, built once per scene, when a rough surface reflects the sky (or
        a bake with mips needs it)."""
        if force or (reflections != "none" and any(is_rough(item.material) for item in frame.items)):
            loaded.sky.ensure_prefiltered(self.prefilter)

    def _camera(self, frame: SceneFrame, name: str | None):
        if name:
            if name not in frame.cameras:
                raise NotFound(f"no camera prim {name} (cameras: {', '.join(frame.cameras) or 'none'})")
            return frame.cameras[name]
        if frame.cameras:
            return next(iter(frame.cameras.values()))
        return default_camera(frame.bounds_min, frame.bounds_max)

    def _prepare_programs(self, loaded: LoadedScene, frame: SceneFrame, options: RenderOptions, strategy: str,
                          probes: list | None = None) -> None:
        """Compile what this frame needs before its clock starts (frame_ms excludes compilation):
        a variant per set of material textures and number of shading probes among the frame's
        items (`probes`: the probe definitions, default the frame's), for its lights and shadows."""
        lights = pack_lights(frame.lights, *self._shadowed_lights(frame)).layout
        definitions = frame.probes if probes is None else probes
        use_probes = options.reflections in PROBE_MODES
        variants = program_variants(frame.items, loaded.gpu.texture,
                                    (lambda item: len(shading_probes(item, definitions))) if use_probes else None)
        self.frame_pass.prepare_programs(options, lights, variants)
        if use_probes and definitions:
            for mode in {"sky", options.reflections}:
                self.capture.prepare_programs(strategy, mode, options.lighting, lights, variants)

    def _strategy(self, loaded: LoadedScene, frame: SceneFrame, options: RenderOptions, captures: bool = True) -> str:
        """The capture strategy: the requested one, or `auto`'s choice, measured once per scene by
        the first frame or bake that `captures` (probes, or shadow cubes); a frame that captures
        nothing leaves `auto` unresolved and measures nothing."""
        if options.strategy != "auto":
            return options.strategy
        if not captures and loaded.auto_strategy is None:
            return options.strategy
        if loaded.auto_strategy is None:
            self._choose_auto_strategy(loaded, frame)
        assert loaded.auto_strategy is not None
        return loaded.auto_strategy

    def _choose_auto_strategy(self, loaded: LoadedScene, frame: SceneFrame) -> None:
        """`auto`: the strategy whose capture of the scene measured fastest (CubeCapture.measure)."""
        loaded.gpu.sync(frame)
        loaded.auto_timings = self.capture.measure(frame, loaded.gpu,
                                                   lambda position: self._environment(loaded, frame, position, None))
        loaded.auto_strategy = min(loaded.auto_timings, key=loaded.auto_timings.__getitem__)

    def _environment(self, loaded: LoadedScene, frame: SceneFrame, eye, shadows: FrameShadows | None) -> Environment:
        shadows = shadows or FrameShadows()
        return Environment(lights=frame.lights, sky_cube=loaded.sky.cube, sky_levels=loaded.sky.levels,
                           sky_sh=loaded.sky.sh, shadow=shadows.distant, eye=np.asarray(eye, np.float32),
                           point_shadows=shadows.points, dummy=self.dummy)

    @staticmethod
    def _shadowed_lights(frame: SceneFrame) -> tuple[int | None, list[int]]:
        """Which lights cast shadows in this frame: the first DistantLight (index or None) and the
        first MAX_POINT_SHADOWS SphereLights, all among the first MAX_LIGHTS lights."""
        if not frame.items:
            return None, []
        lights = list(enumerate(frame.lights[:MAX_LIGHTS]))
        distant = next((k for k, light in lights if light.type == "distant" and light.shadow), None)
        return distant, [k for k, light in lights if light.type == "sphere"][:MAX_POINT_SHADOWS]

    def _shadows(self, frame: SceneFrame, loaded: LoadedScene, strategy: str) -> FrameShadows:
        """The shadowed DistantLight's shadow map and the shadowed SphereLights' shadow cubes."""
        shadows = FrameShadows()
        index, spheres = self._shadowed_lights(frame)
        if index is not None:
            view_projection, texel = self.shadow.fit(frame.lights[index], frame.bounds_min, frame.bounds_max)
            self.shadow.render(view_projection, texel, [(item, loaded.gpu.geometries[item.geometry_key]) for item in frame.items],
                               loaded.gpu.texture, self.capture.max_sagitta_texels)
            shadows.distant = ShadowInfo(index, self.shadow.depth, view_projection, texel, self.shadow.generation)
        if spheres:
            draws = [CaptureDraw(item, loaded.gpu.geometries[item.geometry_key], []) for item in frame.items]
            shadows.points = self.point_shadows.render(strategy, frame.lights, spheres, draws, loaded.gpu.texture,
                                                       frame.bounds_min, frame.bounds_max)
        return shadows

    def _capture_probes(self, loaded: LoadedScene, frame: SceneFrame, options: RenderOptions, strategy: str,
                        shadows: FrameShadows | None, extra_probes=(), mips_also=(), need_sh: bool = False,
                        timer: PhaseTimer | None = None) -> dict:
        """Capture the frame's probes (and `extra_probes`); the probes named in `mips_also` get
        their GGX mip chain whether or not a surface reads it (a bake with --mips)."""
        probes = loaded.probes
        definitions = list(frame.probes) + list(extra_probes)
        with part(timer, "capture.probe_targets"):
            probes.sync(definitions, options.probe_size, sets=2 if options.bounces > 1 else 1)
        return probes.run(strategy, frame.items, loaded.gpu.geometries,
                          lambda position: self._environment(loaded, frame, position, shadows),
                          loaded.gpu.texture, options.reflections, options.lighting, options.bounces,
                          loaded.frame_index, need_sh=need_sh or options.lighting == "lights+probes",
                          mips_for=probes_needing_mips(frame.items, definitions) | dict.fromkeys(mips_also, 1.0),
                          timer=timer)

    # -- bakes ----------------------------------------------------------------------------------

    @on_own_context
    def bake(self, scene_path: str, options: BakeOptions, out_dir: Path, asset_root: str | None = None) -> dict:
        """Capture one probe (by prim path, or an ad-hoc probe at a stage position) as a frame
        would, sky-composite it (rgb + sky (1 - a), coverage kept in A) and write SPEC §4's files
        and manifest.json into `out_dir`. Returns the manifest."""
        options.validate()
        check_preset_tools(options.preset)  # before the capture: a missing encoder is a one-line BadOption
        render = options.render
        timer = PhaseTimer(self.ctx, self.queries)
        with timer.phase("load", gl_pass=False):
            loaded = self.load(scene_path, asset_root)
        with timer.phase("animate"):
            frame = loaded.stage.evaluate(options.time, render.purposes)
            loaded.gpu.sync(frame)
        camera = self._camera(frame, render.camera)
        frame = self._lit(loaded, frame, camera, render.fallback_light)
        probe = self._bake_probe(frame, options)
        strategy = self._strategy(loaded, frame, render)
        size = options.size or (probe.resolution if options.probe is not None else 256)
        others = [p for p in frame.probes if p.path != probe.path]
        extra = [replace(probe, resolution=size)]
        self._prepare_programs(loaded, frame, render, strategy, others + extra)
        render.probe_size = options.size or render.probe_size
        loaded.frame_index = 0
        self._prefilter_sky_if_needed(loaded, frame, render.reflections, force=options.mips)
        with timer.phase("capture", split=True):
            with timer.phase("capture.shadow_maps"):
                shadows = self._shadows(frame, loaded, strategy)
            frame_for_capture = replace(frame, probes=others)
            self._capture_probes(loaded, frame_for_capture, render, strategy, shadows, extra_probes=extra,
                                 mips_also={probe.path} if options.mips else (), timer=timer)
        with timer.phase("readback"):
            levels = read_probe_levels(loaded.probes, probe.path, loaded.sky.filtered, options.mips)
            # Filament's chain: level 0 prefiltered again at cmgen's roughness per level (presets.py)
            filament_levels = (self.prefilter.prefilter_faces(levels[0], filament_level_count(size),
                                                              filament_level_roughness)
                               if options.preset == "filament" else None)
        used = {"strategy_used": strategy, "fallback_light_used": loaded.fallback,
                "scene_warnings": len(loaded.stage.warnings)}
        manifest = write_probe_bake(Path(out_dir), levels, options, probe, frame, Path(scene_path), size,
                                    loaded.stage.up_axis, used, timer, self.gl_renderer, filament_levels)
        if options.probe is None:
            loaded.probes.forget(probe.path)
        self.forward.trim()
        self._enforce_cache_budget()
        return manifest

    def _bake_probe(self, frame: SceneFrame, options: BakeOptions) -> ProbeDef:
        if options.probe is not None:
            for probe in frame.probes:
                if probe.path == options.probe:
                    return probe
            names = ", ".join(p.path for p in frame.probes) or "none"
            raise NotFound(f"no probe {options.probe} in the scene (probes: {names})")
        world = np.asarray(frame.stage_to_world, np.float64) @ np.append(np.asarray(options.position, np.float64), 1.0)
        placement = np.eye(4, dtype=np.float32)
        placement[:3, 3] = world[:3]
        return ProbeDef(path="<position>", position=world[:3].astype(np.float32), world=placement, resolution=256)

    def warm_up(self) -> FrameResult:
        """Compile the default programs and render one small frame of a built-in scene (a mirror
        sphere with its automatic probe, a floor, a sun and a sky), then forget the scene."""
        with resources.as_file(WARM_UP_SCENE) as path:
            result = self.render(str(path), RenderOptions(width=64, height=36, probe_size=16))
            self.evict(str(path))
        return result

    # -- lifetime -------------------------------------------------------------------------------

    @on_own_context
    def live_gl_objects(self) -> int:
        """GL objects alive on this context, as the driver reports them (glIs* per name)."""
        collect_garbage(self.ctx)
        return sum(count_live_gl_objects().values())

    def close(self) -> None:
        """Release every GL object, then the context itself."""
        self.ctx.__enter__()
        for path in list(self.scenes):
            self.evict(path)
        for owner in (self.frame_pass, self.point_shadows, self.capture, self.shadow, self.prefilter,
                      self.sky_programs, self.forward, self.dummy, self.skinning):
            owner.release()
        collect_garbage(self.ctx)
        self.ctx.release()

