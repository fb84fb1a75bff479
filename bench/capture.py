"""Probe capture cost, measured side by side in one process on the running GL driver.

    .venv/bin/python bench/capture.py [--sizes 128,256,512] [--repeat 5] [--probes 1,6,12]

Part 1, per scene and face size: the median capture time (ms, ctx.finish() included) of one probe
with each strategy (`gs`, `instanced`, `multipass`, all with per-face CPU culling), of multipass
with every draw shaded per fragment (no per-vertex shading of small triangles, shading_rate.py),
of multipass with round gprims at full detail (no coarser levels, culling/lod.py), of multipass
with the rasteriser off (GL_RASTERIZER_DISCARD: the clears, vertex work and submission alone), of six
plain passes without culling and of the original single-pass scheme (a geometry shader sending
every triangle to all six faces, no culling), both at full detail as a plain implementation
draws them, and of the floor (one pass of the whole scene, at the capture's levels of detail,
into one face + a trivial layered fill of all six faces), each as a ratio to multipass. All but
"per fragment" shade at the same rate. Runs are interleaved
(every variant once per round, --repeat rounds) so that drift on a shared machine hits all alike.
Then a table of the capture-speed target ratios per scene and size.

Part 2: frame time at --width x --height of the showcase with N authored probes (boxes tiling the
floor, so no automatic probe is left), median of --frame-repeat frames after a warm-up frame.
"""

from __future__ import annotations

import argparse
import os
import shlex
import statistics
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

os.environ.setdefault("EGL_PLATFORM", "surfaceless")
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import moderngl  # noqa: E402
from pxr import Gf, Sdf, Usd, UsdGeom  # noqa: E402

from renderer.engine import RenderEngine  # noqa: E402
from renderer.gl.context import RawGL  # noqa: E402
from renderer.gl.framebuffer import CubeTarget  # noqa: E402
from renderer.gl.shaders import load_program  # noqa: E402
from renderer.options import RenderOptions  # noqa: E402
from renderer.probes.selection import hidden_from  # noqa: E402
from renderer.shading.draws import CaptureDraw, draw_order  # noqa: E402
from renderer.shading.environment import Environment  # noqa: E402
from renderer.shading.targets import LAYER_EXTENSION  # noqa: E402

GL_RASTERIZER_DISCARD = 0x8C89
SHOWCASE = REPO / "service" / "bundled_scenes" / "reflections_showcase.usda"
# scene -> (time code, probe whose capture is measured: the showcase's mirror sphere's automatic probe)
CAPTURE_SCENES = {
    "reflections_showcase": (12.0, "/World/Spheres/MirrorOrbit/MirrorSphere"),
    "stress": (12.0, "/World/StressProbe"),
}
VARIANTS = ("gs", "instanced", "multipass", "per_fragment", "full_detail", "no_raster", "plain", "original", "floor")
VARIANT_TITLES = {"gs": "gs", "instanced": "instanced", "multipass": "multipass",
                  "per_fragment": "multipass, per fragment", "full_detail": "multipass, full detail",
                  "no_raster": "multipass, rasteriser off",
                  "plain": "six plain passes (no culling)",
                  "original": "original GS (no culling)", "floor": "floor"}
STRATEGY_VARIANTS = ("gs", "instanced", "multipass")
# name (target) -> ratio of the medians, given the fastest strategy
TARGET_RATIOS = {
    "original GS / gs (>= 2 on stress)": lambda ms, fastest: ms["original"] / ms["gs"],
    "six plain passes / fastest (>= 2)": lambda ms, fastest: ms["plain"] / ms[fastest],
    "fastest / floor (<= 2)": lambda ms, fastest: ms[fastest] / ms["floor"],
    "multipass per fragment / multipass": lambda ms, fastest: ms["per_fragment"] / ms["multipass"],
    "multipass full detail / multipass": lambda ms, fastest: ms["full_detail"] / ms["multipass"],
    "multipass rasteriser off / multipass": lambda ms, fastest: ms["no_raster"] / ms["multipass"],
}


class CaptureBench:
    """One scene's probe capture in every variant, at one face size."""

    def __init__(self, engine: RenderEngine, scene: str, time_code: float, probe_path: str):
        self.engine = engine
        loaded = engine.load(str(REPO / "service" / "bundled_scenes" / f"{scene}.usda"))
        frame = loaded.stage.evaluate(time_code)
        loaded.gpu.sync(frame)
        self.probe = next(p for p in frame.probes if p.path == probe_path)
        self.draws = draw_order([CaptureDraw(item, loaded.gpu.geometries[item.geometry_key], [])
                                 for item in frame.items if not hidden_from(self.probe, item)], self.probe.position)
        self.triangles = sum(frame.geometries[d.item.geometry_key].triangle_count for d in self.draws)
        self.environment = Environment(lights=frame.lights, sky_cube=loaded.sky.cube, sky_levels=loaded.sky.levels,
                                       sky_sh=loaded.sky.sh, shadow=None, eye=self.probe.position, dummy=engine.dummy)
        self.textures = loaded.gpu.texture
        self.fill = load_program(engine.ctx, "cubemap_fill.vert", "sky_to_cube.frag", extensions=LAYER_EXTENSION)
        self.fill["u_skyColor"].value = (0.5, 0.5, 0.5)
        self.fill["u_hasTexture"].value = False
        self.fill["u_worldToDome"].value = (1, 0, 0, 0, 1, 0, 0, 0, 1)
        self.fill_vao = engine.ctx.vertex_array(self.fill, [])

    def capture(self, target: CubeTarget, strategy: str, faces=(0, 1, 2, 3, 4, 5), culling: bool = True) -> None:
        p = self.probe
        self.engine.capture.capture(strategy, target, p.position, p.near, p.far, self.draws, self.environment,
                                    self.textures, "sky", "lights", faces, culling=culling)

    @contextmanager
    def capture_setting(self, name: str, value: float):
        """The engine's CubeCapture with attribute `name` set to `value` for the block."""
        kept = getattr(self.engine.capture, name)
        setattr(self.engine.capture, name, value)
        try:
            yield
        finally:
            setattr(self.engine.capture, name, kept)

    def run(self, variant: str, target: CubeTarget) -> None:
        if variant in ("original", "plain", "full_detail"):
            with self.capture_setting("max_sagitta_texels", 0.0):
                if variant == "full_detail":
                    self.capture(target, "multipass")
                else:
                    self.capture(target, "gs" if variant == "original" else "multipass", culling=False)
        elif variant == "no_raster":
            raw = RawGL.get()
            raw.glEnable(GL_RASTERIZER_DISCARD)
            try:
                self.capture(target, "multipass")
                self.engine.ctx.finish()
            finally:
                raw.glDisable(GL_RASTERIZER_DISCARD)
        elif variant == "per_fragment":
            with self.capture_setting("vertex_shading_max_texels", 0.0):
                self.capture(target, "multipass")
        elif variant == "floor":
            self.capture(target, "multipass", faces=(0,), culling=False)  # every triangle once, into one face
            target.use(target.layered)
            self.engine.ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE | moderngl.BLEND)
            self.fill_vao.render(moderngl.TRIANGLES, vertices=3, instances=6)
        else:
            self.capture(target, variant)
        self.engine.ctx.finish()

    def medians(self, size: int, repeat: int) -> dict[str, float]:
        target = CubeTarget(self.engine.ctx, size, f"bench:{size}")
        try:
            for variant in VARIANTS:  # warm-up: compile, upload, fault in
                self.run(variant, target)
            samples: dict[str, list[float]] = {v: [] for v in VARIANTS}
            for _ in range(repeat):
                for variant in VARIANTS:
                    start = time.perf_counter()
                    self.run(variant, target)
                    samples[variant].append((time.perf_counter() - start) * 1e3)
            return {v: statistics.median(s) for v, s in samples.items()}
        finally:
            target.release()

    def release(self) -> None:
        self.fill_vao.release()
        self.fill.release()


def probes_scene(folder: Path, count: int) -> Path:
    """The showcase (as a sublayer) with `count` authored probes whose boxes tile its floor along x."""
    path = folder / f"showcase_{count}_probes.usda"
    stage = Usd.Stage.CreateNew(str(path))
    stage.GetRootLayer().subLayerPaths.append(str(SHOWCASE))
    stage.SetDefaultPrim(stage.GetPrimAtPath("/World"))
    width = 30.0 / count
    for k in range(count):
        centre = Gf.Vec3d(-15.0 + width * (k + 0.5), 1.5, 0.0)
        probe = UsdGeom.Xform.Define(stage, f"/World/BenchProbes/Probe{k:02d}")
        probe.AddTranslateOp().Set(centre)
        prim = probe.GetPrim()
        half = Gf.Vec3f(width / 2, 0.0, 15.0)
        low, high = Gf.Vec3f(-half[0], -1.5, -half[2]), Gf.Vec3f(half[0], 6.5, half[2])
        for name, value in (("boxMin", low), ("boxMax", high)):
            prim.CreateAttribute(f"probe:{name}", Sdf.ValueTypeNames.Float3, False, Sdf.VariabilityUniform).Set(value)
        prim.CreateAttribute("probe:blendDistance", Sdf.ValueTypeNames.Float, False, Sdf.VariabilityUniform).Set(0.0)
    stage.GetRootLayer().Save()
    return path


def frame_medians(engine: RenderEngine, path: Path, options: RenderOptions, repeat: int) -> dict:
    engine.render(str(path), options)  # warm-up: load, compile, choose the strategy
    results = [engine.render(str(path), options).stats for _ in range(repeat)]
    return {
        "probes": results[0]["probes"],
        "strategy": results[0]["strategy"],
        "frame": statistics.median(r["frame_ms"] for r in results),
        "capture": statistics.median(r["phases_ms"]["capture"] for r in results),
        "shade": statistics.median(r["phases_ms"]["shade"] for r in results),
    }


def cell(ms: float, reference: float) -> str:
    return f"{ms:.1f} ({ms / reference:.2f}x)"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="128,256,512", help="face sizes, comma-separated")
    parser.add_argument("--repeat", type=int, default=5, help="interleaved rounds per face size (median)")
    parser.add_argument("--scenes", default=",".join(CAPTURE_SCENES))
    parser.add_argument("--probes", default="1,6,12", help="probe counts for the frame-time table ('' skips it)")
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=720)
    parser.add_argument("--probe-size", type=int, default=128, help="face size of the frame-time probes")
    parser.add_argument("--frame-strategy", default="auto")
    parser.add_argument("--frame-repeat", type=int, default=3)
    args = parser.parse_args()
    if args.repeat < 5:
        parser.error("--repeat must be at least 5 (medians of interleaved runs)")
    engine = RenderEngine()
    print(f"GL_RENDERER: {engine.gl_renderer}")
    print("command: .venv/bin/python bench/capture.py " + " ".join(shlex.quote(a) for a in sys.argv[1:]) + "\n")

    print(f"Capture of one probe, median ms of {args.repeat} interleaved runs (ratio to multipass)\n")
    print("| scene | triangles | face size | " + " | ".join(VARIANT_TITLES[v] for v in VARIANTS) + " |")
    print("|---|---|---|" + "---|" * len(VARIANTS))
    ratios: dict[str, dict[str, float]] = {}  # "scene size" -> ratio name -> value
    for scene in args.scenes.split(","):
        time_code, probe_path = CAPTURE_SCENES[scene]
        bench = CaptureBench(engine, scene, time_code, probe_path)
        for size in (int(s) for s in args.sizes.split(",")):
            ms = bench.medians(size, args.repeat)
            cells = " | ".join(cell(ms[v], ms["multipass"]) for v in VARIANTS)
            print(f"| {scene} | {bench.triangles} | {size} | {cells} |", flush=True)
            fastest = min(STRATEGY_VARIANTS, key=ms.get)
            ratios[f"{scene} {size}"] = {name: ratio(ms, fastest) for name, ratio in TARGET_RATIOS.items()}
        bench.release()
        engine.evict(str(REPO / "service" / "bundled_scenes" / f"{scene}.usda"))
    print("\nTarget ratios (fastest: the quickest of the three strategies at that scene and size)\n")
    print("| ratio (target) | " + " | ".join(ratios) + " |")
    print("|---|" + "---|" * len(ratios))
    for name in TARGET_RATIOS:
        print(f"| {name} | " + " | ".join(f"{r[name]:.2f}" for r in ratios.values()) + " |")

    if not args.probes:
        return
    print(f"\nFrame of reflections_showcase at {args.width}x{args.height}, probe faces {args.probe_size}, "
          f"median of {args.frame_repeat} frames\n")
    print("| probes | strategy | frame ms | capture ms | shade ms | capture ms per probe |")
    print("|---|---|---|---|---|---|")
    options = RenderOptions(width=args.width, height=args.height, probe_size=args.probe_size, strategy=args.frame_strategy)
    with tempfile.TemporaryDirectory() as folder:
        for count in (int(n) for n in args.probes.split(",")):
            path = probes_scene(Path(folder), count)
            m = frame_medians(engine, path, options, args.frame_repeat)
            print(f"| {m['probes']} | {m['strategy']} | {m['frame']:.1f} | {m['capture']:.1f} | {m['shade']:.1f} | "
                  f"{m['capture'] / max(m['probes'], 1):.1f} |", flush=True)
            engine.evict(str(path))
    engine.close()


if __name__ == "__main__":
    main()
