"""Instanced drawing against one merged mesh and against one draw per instance, side by side.

    .venv/bin/python bench/instancing.py [--instances 1000 --triangles 20000 --repeat 5]
                                         [--width 960 --height 540]

Generates a prototype mesh of --triangles triangles (a latitude-longitude sphere of radius 1) and
two scenes of it: a PointInstancer of --instances instances on a cubic grid three units apart, and
the same triangles merged into one mesh. Frames (no reflections, 4x MSAA) of three variants are
interleaved --repeat times after one warm-up frame each: `instanced` (one instanced draw of the
prototype), `merged` (one draw of the merged mesh) and `separate` (the instancer's instances as
one draw call each, the scheme before instancing). Prints the median frame_ms and shade phase of
each, instanced / merged and separate / instanced.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("EGL_PLATFORM", "surfaceless")
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402
from pxr import Gf, Usd, UsdGeom, Vt  # noqa: E402

from renderer.engine import RenderEngine  # noqa: E402
from renderer.options import RenderOptions  # noqa: E402

SPACING = 3.0  # units between instance centres


def sphere_mesh(triangles: int) -> tuple[np.ndarray, np.ndarray]:
    """(points (V, 3), quads (Q, 4)) of a unit latitude-longitude sphere of about `triangles`
    triangles: n rings of 2n quads, 4 n^2 triangles."""
    n = max(2, round((triangles / 4) ** 0.5))
    theta = np.linspace(0.0, np.pi, n + 1)
    phi = np.linspace(0.0, 2.0 * np.pi, 2 * n + 1)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    points = np.stack([np.sin(t) * np.cos(p), np.cos(t), -np.sin(t) * np.sin(p)], axis=-1).reshape(-1, 3)
    row = 2 * n + 1
    i, j = np.meshgrid(np.arange(n), np.arange(2 * n), indexing="ij")
    corner = (i * row + j).ravel()
    quads = np.stack([corner, corner + row, corner + row + 1, corner + 1], axis=1)
    return points.astype(np.float32), quads


def grid(count: int) -> np.ndarray:
    side = int(np.ceil(count ** (1 / 3)))
    cells = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)[:count]
    return (cells - (side - 1) / 2) * SPACING


def define_mesh(stage: Usd.Stage, path: str, points: np.ndarray, quads: np.ndarray) -> None:
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(quads), 4, np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(quads.ravel().astype(np.int32)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateDisplayColorAttr([Gf.Vec3f(0.8, 0.5, 0.3)])


def new_stage(path: Path, count: int) -> Usd.Stage:
    """A stage with a camera that sees the whole grid of `count`."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    extent = float(np.abs(grid(count)).max()) + 1.0
    camera = UsdGeom.Camera.Define(stage, "/Camera")
    camera.CreateFocalLengthAttr(18.0)
    camera.CreateClippingRangeAttr(Gf.Vec2f(1.0, 1000.0))
    camera.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.0, 3.6 * extent))  # every instance in view
    return stage


def write_scenes(folder: Path, count: int, triangles: int) -> dict[str, Path]:
    points, quads = sphere_mesh(triangles)
    centres = grid(count)
    instanced = folder / "instanced.usda"
    stage = new_stage(instanced, count)
    instancer = UsdGeom.PointInstancer.Define(stage, "/Grid")
    define_mesh(stage, "/Grid/Prototype", points, quads)
    instancer.CreatePrototypesRel().SetTargets(["/Grid/Prototype"])
    instancer.CreateProtoIndicesAttr(Vt.IntArray.FromNumpy(np.zeros(count, np.int32)))
    instancer.CreatePositionsAttr(Vt.Vec3fArray.FromNumpy(centres.astype(np.float32)))
    stage.GetRootLayer().Save()
    merged = folder / "merged.usdc"
    stage = new_stage(merged, count)
    all_points = (points[None] + centres[:, None].astype(np.float32)).reshape(-1, 3)
    all_quads = (quads[None] + (np.arange(count) * len(points))[:, None, None]).reshape(-1, 4)
    define_mesh(stage, "/Merged", all_points, all_quads)
    stage.GetRootLayer().Save()
    return {"instanced": instanced, "merged": merged, "separate": instanced}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--instances", type=int, default=1000)
    parser.add_argument("--triangles", type=int, default=20000, help="of the prototype")
    parser.add_argument("--repeat", type=int, default=5, help="interleaved frames per variant (median)")
    parser.add_argument("--width", type=int, default=960)
    parser.add_argument("--height", type=int, default=540)
    args = parser.parse_args()
    if args.instances < 1 or args.triangles < 16 or args.repeat < 1:
        parser.error("--instances, --triangles and --repeat must be positive (--triangles at least 16)")
    options = RenderOptions(width=args.width, height=args.height, reflections="none")
    engine = RenderEngine()
    samples: dict[str, list[tuple[float, float]]] = {}
    with tempfile.TemporaryDirectory() as folder:
        scenes = write_scenes(Path(folder), args.instances, args.triangles)

        def frame(variant: str) -> tuple[float, float, int]:
            engine.frame_pass.instancing = variant != "separate"
            stats = engine.render(str(scenes[variant]), options).stats
            return stats["frame_ms"], stats["phases_ms"]["shade"], stats["triangles_drawn"]

        drawn = {variant: frame(variant)[2] for variant in scenes}  # warm-up: loads, uploads, programs
        calls = {}
        for _ in range(args.repeat):
            for variant in scenes:
                frame_ms, shade_ms, _ = frame(variant)
                samples.setdefault(variant, []).append((frame_ms, shade_ms))
                calls[variant] = engine.frame_pass.counts.calls
    print(f"$ .venv/bin/python bench/instancing.py --instances {args.instances} --triangles {args.triangles} "
          f"--repeat {args.repeat} --width {args.width} --height {args.height}")
    print(f"{engine.gl_renderer}; {args.width}x{args.height}, 4x MSAA, medians of {args.repeat} interleaved frames")
    print("| variant | draw calls | triangles drawn | frame ms | shade ms |")
    print("| --- | ---: | ---: | ---: | ---: |")
    median = {}
    for variant, rows in samples.items():
        median[variant] = (statistics.median(r[0] for r in rows), statistics.median(r[1] for r in rows))
        print(f"| {variant} | {calls[variant]} | {drawn[variant]} | {median[variant][0]:.1f} | {median[variant][1]:.1f} |")
    print(f"instanced / merged frame time: {median['instanced'][0] / median['merged'][0]:.2f}x (target <= 1.5x); "
          f"separate / instanced: {median['separate'][0] / median['instanced'][0]:.2f}x")


if __name__ == "__main__":
    main()
