"""Reflection probes on the GPU: their cube targets, update schedules, capture rounds (bounces),
prefiltered mips and SH9 (SPEC §2); which probes shade which item is selection.py's.

Bounces: round 1 captures every probe with reflective surfaces shaded as in `sky` mode; round k
uses the probes of round k - 1 (two target sets, ping-pong); the frame uses the last round's.

Kept faces: with one bounce a capture depends only on the probe (position, clipping range, size),
its draws (geometry, pose, world matrix, material, sidedness, reflection amount), the shading
environment (lights, sky, shadow maps and cubes as drawn) and the modes, so a face whose capture
would see the same (`capture_key`) as the one it holds is not captured again: a camera moving
through a still scene, or a still scene at another time code, keeps its probes. It still counts
as captured (`captured_faces`: the schedule's faces, all up to date).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Hashable
from dataclasses import dataclass, field

import moderngl
import numpy as np

from ..capture.cube import ALL_FACES, CubeCapture
from ..capture.prefilter import Prefilter, levels_read
from ..cubemap.faces import Face, face_directions
from ..cubemap.layouts import sample_cubemap
from ..cubemap.sh import radiance_sh9
from ..gl.framebuffer import CubeTarget
from ..gl.timing import PhaseTimer, part
from ..passes.shadow import kept_key
from ..scene.types import DrawItem, ProbeDef
from ..shading.draws import CaptureDraw, draw_order
from ..shading.environment import Environment, ProbeBinding, debug_color
from .selection import hidden_from, shading_probes


def schedule_faces(probe: ProbeDef, frame_index: int) -> tuple[int, ...]:
    """Faces to capture on a sequence's frame `frame_index` (0 = the first, which captures all):
    everyFrame: all; once: frame 0 only; everyNFrames: frames 0, N, 2N...; timeSliced: face
    (k - 1) mod 6 on frame k >= 1."""
    if frame_index == 0 or probe.update == "everyFrame":
        return ALL_FACES
    if probe.update == "once":
        return ()
    if probe.update == "everyNFrames":
        return ALL_FACES if frame_index % max(1, probe.interval) == 0 else ()
    if probe.update == "timeSliced":
        return ((frame_index - 1) % 6,)
    return ALL_FACES


@dataclass
class ProbeGpu:
    """One probe's GPU state: capture targets (one per bounce set), optional prefiltered mips, SH9;
    filtered_by[k]: the Prefilter that filled filtered[k] from the faces its level 0 holds and how
    many levels it filled (None: none yet); sh_sky[k]: the sky sh[k] was composited over while sh[k]
    is the SH9 of those faces (None: not known to be)."""

    definition: ProbeDef
    size: int
    targets: list[CubeTarget]
    filtered: list[CubeTarget | None] = field(default_factory=list)
    filtered_by: list[tuple[Prefilter, int] | None] = field(default_factory=list)
    sh: list[np.ndarray] = field(default_factory=list)
    sh_sky: list[np.ndarray | None] = field(default_factory=list)
    world_to_local: np.ndarray = field(default_factory=lambda: np.eye(4, dtype=np.float32))
    # per target set, per face: the capture_key of what the face holds (None: unknown), and what
    # those keys name by id, held so that the ids stay theirs
    face_keys: list[list[tuple | None]] = field(default_factory=list)
    key_holds: list[list] = field(default_factory=list)

    def remember(self, index: int, key: tuple | None, captured: tuple[int, ...], holds: list) -> None:
        """Faces `captured` of target set `index` now hold capture `key` (None: not keyed), whose
        ids name `holds`; the set's other faces keep their key only if it is this one (one key's
        objects are held per set)."""
        keys = self.face_keys[index]
        for f in ALL_FACES:
            keys[f] = key if key is not None and (f in captured or keys[f] == key) else None
        self.key_holds[index] = holds if key is not None else []

    def binding(self, index: int) -> ProbeBinding:
        d = self.definition
        filtered = self.filtered[index]
        box = (d.box_min, d.box_max) if d.box_min is not None and d.box_max is not None else None
        influence = (d.influence_min, d.influence_max) if d.influence_min is not None and d.influence_max is not None else None
        cube = filtered.color if filtered is not None else self.targets[index].color
        assert cube is not None  # probe targets have a colour cube
        return ProbeBinding(
            cube=cube,
            levels=filtered.levels if filtered is not None else 1,
            world_to_local=self.world_to_local, local_to_world=np.asarray(d.world, np.float32),
            position=np.asarray(d.position, np.float32), box=box, influence=influence,
            blend=d.blend_distance, priority=d.priority, sh=self.sh[index], debug_color=debug_color(d.path))

    @property
    def nbytes(self) -> int:
        return sum(t.nbytes for t in self.targets) + sum(f.nbytes for f in self.filtered if f is not None)

    def release(self) -> None:
        for target in self.targets + [f for f in self.filtered if f is not None]:
            target.release()


class ProbeSystem:
    """All probes of one scene; state (and schedules) persist from frame to frame of a sequence."""

    def __init__(self, ctx: moderngl.Context, capture: CubeCapture, prefilter: Prefilter, sky_faces: np.ndarray):
        self.ctx = ctx
        self.sky_faces = sky_faces  # (6, n, n, 4) sky radiance, for sky-composited SH9
        self._sky_samples: dict[int, np.ndarray] = {}  # face size -> sky_at_texels of _sampled_sky
        self._sampled_sky: np.ndarray | None = None
        self.capture = capture
        self.prefilter = prefilter
        self.probes: dict[str, ProbeGpu] = {}
        self.current = 0  # index of the target set holding the latest round
        self.sets = 1  # target sets per probe: 2 (ping-pong) when bounces > 1
        self.kept: dict[str, list[str]] = {}  # the last run's scheduled faces kept, not captured again, per probe

    def sync(self, definitions: list[ProbeDef], size_override: int | None, sets: int) -> None:
        """Create, resize or release probe targets to match the frame's probes."""
        self.sets = sets
        wanted = {d.path: d for d in definitions}
        for path in list(self.probes):
            gpu = self.probes[path]
            size = size_override or wanted[path].resolution if path in wanted else None
            if path not in wanted or gpu.size != size or len(gpu.targets) != sets:
                self.probes.pop(path).release()
        for path, definition in wanted.items():
            size = size_override or definition.resolution
            if path not in self.probes:
                targets = [CubeTarget(self.ctx, size, f"probe:{path}#{k}") for k in range(sets)]
                self.probes[path] = ProbeGpu(definition, size, targets, [None] * sets, [None] * sets,
                                             [np.zeros((9, 3), np.float32) for _ in range(sets)], [None] * sets,
                                             face_keys=[[None] * len(ALL_FACES) for _ in range(sets)],
                                             key_holds=[[] for _ in range(sets)])
            gpu = self.probes[path]
            gpu.definition = definition
            gpu.world_to_local = np.linalg.inv(np.asarray(definition.world, np.float64)).astype(np.float32)

    def bindings_for(self, item: DrawItem, index: int | None = None) -> list[ProbeBinding]:
        """The bindings of shading_probes(item, …) from target set `index` (default: the current)."""
        index = self.current if index is None else index
        chosen = shading_probes(item, [gpu.definition for gpu in self.probes.values()])
        bindings = [self.probes[d.path].binding(index) for d in chosen]
        if chosen and chosen[0].automatic:
            bindings[0].influence = None
        return bindings

    def run(self, strategy: str, items: list[DrawItem], geometries: dict, environment_for, textures,
            reflections: str, lighting: str, bounces: int, frame_index: int, need_sh: bool,
            mips_for: dict[str, float], timer: PhaseTimer | None = None) -> dict[str, list[str]]:
        """Capture rounds for one frame; returns the faces captured per probe path. The probes
        in `mips_for` (path -> the highest roughness read) get the levels of their GGX mip chain
        that roughness reads (levels_read) after each capture; the others drop theirs. With
        `timer`, its parts capture.probe_faces, capture.prefilter and capture.sh time the work."""
        captured: dict[str, list[str]] = {}
        self.kept = {}
        drawn: set[str] = set()  # probes with a face captured in this run
        schedule = {path: schedule_faces(gpu.definition, frame_index) for path, gpu in self.probes.items()}
        for round_index in range(bounces):
            write = round_index % self.sets
            read = self.current
            round_mode = "sky" if round_index == 0 else reflections
            for path, gpu in self.probes.items():
                faces = schedule[path]
                if not faces:
                    continue
                d = gpu.definition
                with part(timer, "capture.probe_faces"):
                    draws = [CaptureDraw(item, geometries[item.geometry_key],
                                         self.bindings_for(item, read) if round_index > 0 else [])
                             for item in items if not hidden_from(d, item)]
                    environment = environment_for(d.position)
                    stale, key = faces, None
                    if bounces == 1:  # what a capture sees is all in its key (the module)
                        key = capture_key(strategy, gpu, draws, environment, round_mode, lighting, self.capture)
                        stale = tuple(f for f in faces if gpu.face_keys[write][f] != key)
                    if stale:
                        self.capture.capture(strategy, gpu.targets[write], d.position, d.near, d.far,
                                             draw_order(draws, d.position), environment, textures,
                                             round_mode, lighting, stale)
                        gpu.remember(write, key, stale, [d.geometry for d in draws] + [environment.sky_cube])
                        drawn.add(path)
                captured[path] = [Face(f).name.lower() for f in faces]
                self.kept[path] = [Face(f).name.lower() for f in faces if f not in stale]
            self.current = write
            for path, gpu in self.probes.items():
                if schedule[path]:
                    self._finish(gpu, write, mips_for.get(path), need_sh, timer, path in drawn)
        return captured

    def _finish(self, gpu: ProbeGpu, index: int, roughest: float | None, need_sh: bool, timer: PhaseTimer | None,
                drawn: bool) -> None:
        """The chain and SH9 of target set `index` after a run; `drawn`: some face was captured (else
        every face was kept, and what was made of them last still holds)."""
        with part(timer, "capture.prefilter"):
            kept = self._prefilter(gpu, index, roughest, drawn)
        if drawn and not kept:
            gpu.sh_sky[index] = None
        if need_sh and gpu.sh_sky[index] is not self.sky_faces:  # new faces or a new sky
            with part(timer, "capture.sh"):
                gpu.sh[index] = self.sky_composited_sh(gpu, index)
                gpu.sh_sky[index] = self.sky_faces  # until new faces (above) or a new sky

    def _prefilter(self, gpu: ProbeGpu, index: int, roughest: float | None, drawn: bool) -> bool | None:
        """The GGX levels read at roughness up to `roughest` (None: no mips: an earlier chain is
        dropped); the levels above them keep an earlier capture's (or the zeros of a new chain),
        which no surface weighs. A probe
        not captured every frame gets every level: later frames, with rougher receivers maybe,
        read its chain without capturing it again. Faces bit-equal to those the chain was filtered
        from (its level 0 is their copy) are not filtered again: its levels are what the filter
        would write; faces not `drawn` (all kept) are those the chain was filtered from (every capture
        is followed by its filtering or the chain's release), so they are not even compared. Returns
        whether the chain was kept so (None: no chain, nothing to compare)."""
        filtered = gpu.filtered[index]
        if roughest is not None:
            if filtered is None:
                filtered = gpu.filtered[index] = CubeTarget(self.ctx, gpu.size, f"probe:{gpu.definition.path}#{index}.mips",
                                                            color_mips=True, with_depth=False)
                gpu.filtered_by[index] = None
                for level in range(filtered.levels):  # finite where a whole lod fetches at weight 0
                    filtered.color_level(level).clear()
            every_frame = gpu.definition.update == "everyFrame"
            computed = levels_read(roughest, filtered.levels) if every_frame else filtered.levels
            done = gpu.filtered_by[index]
            if done is not None and done[0] is self.prefilter and done[1] >= computed \
                    and (not drawn or gpu.targets[index].same_faces(filtered)):
                return True
            color = gpu.targets[index].color
            assert color is not None  # probe targets have a colour cube
            self.prefilter.run(color, gpu.size, filtered, computed=computed)
            gpu.filtered_by[index] = (self.prefilter, computed)
            return False
        if filtered is not None:  # mips of an earlier capture would be read instead of this one
            filtered.release()
            gpu.filtered[index] = None
            gpu.filtered_by[index] = None
        return None

    def sky_at(self, n: int) -> np.ndarray:
        """sky_at_texels of sky_faces for n x n faces, kept while sky_faces is the same array (the
        sky is static: sampling it at each of 6 n^2 texels took 140 ms of a 256^2 probe's SH)."""
        if self._sampled_sky is not self.sky_faces:
            self._sky_samples.clear()
            self._sampled_sky = self.sky_faces
        if n not in self._sky_samples:
            self._sky_samples[n] = sky_at_texels(self.sky_faces, n)
        return self._sky_samples[n]

    def sky_composited_sh(self, gpu: ProbeGpu, index: int) -> np.ndarray:
        return radiance_sh9(composite_sky(gpu.targets[index].read_faces(), self.sky_at(gpu.size)))

    def forget_kept(self) -> None:
        """Forget what every probe's faces hold, so that the next run captures every scheduled face
        (benchmarks, tests)."""
        for gpu in self.probes.values():
            for index in range(len(gpu.face_keys)):
                gpu.remember(index, None, (), [])

    def forget(self, path: str) -> None:
        """Release one probe's targets (an ad-hoc bake probe)."""
        gpu = self.probes.pop(path, None)
        if gpu is not None:
            gpu.release()

    def release(self) -> None:
        for gpu in self.probes.values():
            gpu.release()
        self.probes.clear()


def capture_key(strategy: str, gpu: ProbeGpu, draws: list[CaptureDraw], environment: Environment,
                reflections: str, lighting: str, capture: CubeCapture) -> tuple:
    """Everything a one-bounce capture of `gpu`'s probe depends on (the module): equal keys, equal
    faces. Ids name the geometries (one that changes is uploaded anew) and the sky cube; whoever
    keeps a key holds them (ProbeGpu.key_holds). Materials are frozen and compare by value."""
    d = gpu.definition
    shadow = environment.shadow
    return (
        strategy, gpu.size, np.asarray(d.position, np.float64).tobytes(), d.near, d.far, reflections, lighting,
        capture.vertex_shading_max_texels, capture.max_sagitta_texels,
        kept_key([(draw.item, draw.geometry) for draw in draws]),  # geometries, poses, world matrices
        tuple((draw.item.material, draw.item.double_sided, draw.item.reflection_amount) for draw in draws),
        exact_key(environment.lights), id(environment.sky_cube), environment.sky_levels,
        np.asarray(environment.sky_sh, np.float32).tobytes(),
        None if shadow is None else (shadow.light_index, np.asarray(shadow.view_projection, np.float32).tobytes(),
                                     shadow.texel_world, shadow.generation),
        tuple((s.light_index, s.near, s.far, s.generation) for s in environment.point_shadows),
    )


def exact_key(value) -> Hashable:
    """A key equal exactly when the values are: dataclasses field by field, arrays by dtype, shape
    and bytes, containers item by item (a numpy repr rounds)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return type(value).__name__, tuple(exact_key(getattr(value, f.name)) for f in dataclasses.fields(value))
    if isinstance(value, np.ndarray):
        return value.dtype.str, value.shape, value.tobytes()
    if isinstance(value, dict):
        return tuple((k, exact_key(v)) for k, v in value.items())
    if isinstance(value, (list, tuple)):
        return tuple(exact_key(v) for v in value)
    return value


def sky_at_texels(sky_faces: np.ndarray, n: int) -> np.ndarray:
    """(6, n, n, 3) float32: the sky cube `sky_faces` sampled along every texel centre of n x n faces."""
    return sample_cubemap(sky_faces, face_directions(n))[..., :3]


def composite_sky(faces: np.ndarray, sky: np.ndarray) -> np.ndarray:
    """Sky-composited radiance rgb + sky (1 - a), coverage kept in alpha; `sky`: sky_at_texels
    for the faces' size."""
    out = faces.copy()
    out[..., :3] = faces[..., :3] + sky * (1.0 - faces[..., 3:4])
    return out


