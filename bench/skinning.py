"""Skinned frames: UsdSkel skinning on the GPU against the CPU path it replaced, side by side.

    .venv/bin/python bench/skinning.py [--points 100000 --joints 12 --repeat 5]
                                       [--width 640 --height 360]

Generates a UsdSkel scene: a tube of about --points points on a chain of --joints joints, each
point weighing its four nearest joints, the joints swaying about Z over time; once without and
once with authored normals. Variants, interleaved --repeat times (one new time code each) after
one warm-up frame each:
  `cpu`: the path before GPU skinning: the renderer's numpy skinning of the points
         (scene/skinning.py Skin.points) and a mesh with those points time-sampled, which the
         loader rebuilds (triangulation, normals from the skinned points) and GpuScene uploads
         anew each frame; its frame time is that frame's plus the numpy skinning's;
  `gpu`: the skinned stage itself, posed by gpu_skinning.py's compute shaders (normals computed
         from the skinned triangles on the GPU);
  `gpu authored`: the same with authored normals, skinned as UsdSkelSkinNormalsLBS does.
Prints the median frame_ms, animate phase and its parts (evaluate, sync, skin) of each, and
cpu / gpu.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("EGL_PLATFORM", "surfaceless")
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdSkel, Vt  # noqa: E402

from renderer.engine import RenderEngine  # noqa: E402
from renderer.options import RenderOptions  # noqa: E402
from renderer.scene.skinning import Skin, SkinFinder  # noqa: E402
from renderer.scene.types import Warnings  # noqa: E402

SEGMENTS = 400  # points around the tube
HEIGHT, RADIUS = 10.0, 0.6
INFLUENCES = 4
SWAY_DEGREES = 12.0  # each joint's largest turn about Z


def tube(points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points (P, 3), quads (Q, 4), outward normals (P, 3)) of an open tube along +Y."""
    rings = max(2, round(points / SEGMENTS))
    y = np.linspace(0.0, HEIGHT, rings)
    angle = np.linspace(0.0, 2.0 * np.pi, SEGMENTS, endpoint=False)
    a, h = np.meshgrid(angle, y)
    normals = np.stack([np.cos(a), np.zeros_like(a), -np.sin(a)], axis=-1).reshape(-1, 3)
    positions = (RADIUS * normals + np.stack([np.zeros_like(h), h, np.zeros_like(h)], axis=-1).reshape(-1, 3))
    i, j = np.meshgrid(np.arange(rings - 1), np.arange(SEGMENTS), indexing="ij")
    corner, right = (i * SEGMENTS + j).ravel(), (i * SEGMENTS + (j + 1) % SEGMENTS).ravel()
    quads = np.stack([corner, right, right + SEGMENTS, corner + SEGMENTS], axis=1)
    return positions.astype(np.float32), quads, normals.astype(np.float32)


def write_skinned(path: Path, points: int, joints: int, times: list[float], authored_normals: bool) -> None:
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    stage.SetStartTimeCode(times[0])
    stage.SetEndTimeCode(times[-1])
    camera = UsdGeom.Camera.Define(stage, "/Camera")
    camera.CreateFocalLengthAttr(24.0)
    camera.AddTranslateOp().Set(Gf.Vec3d(0.0, HEIGHT / 2, 2.2 * HEIGHT))
    UsdGeom.XformCommonAPI(UsdLux.DistantLight.Define(stage, "/Light")).SetRotate(Gf.Vec3f(-30.0, 20.0, 0.0))
    root = UsdSkel.Root.Define(stage, "/Root")
    skeleton = UsdSkel.Skeleton.Define(stage, "/Root/Skel")
    names = ["/".join(f"j{k}" for k in range(n + 1)) for n in range(joints)]
    length = HEIGHT / (joints - 1)
    skeleton.CreateJointsAttr(names)
    skeleton.CreateBindTransformsAttr(Vt.Matrix4dArray([Gf.Matrix4d().SetTranslate(Gf.Vec3d(0, k * length, 0)) for k in range(joints)]))
    local = [Gf.Matrix4d().SetTranslate(Gf.Vec3d(0, 0 if k == 0 else length, 0)) for k in range(joints)]
    skeleton.CreateRestTransformsAttr(Vt.Matrix4dArray(local))
    anim = UsdSkel.Animation.Define(stage, "/Root/Anim")
    anim.CreateJointsAttr(names)
    anim.CreateTranslationsAttr(Vt.Vec3fArray([Gf.Vec3f(0, 0 if k == 0 else length, 0) for k in range(joints)]))
    anim.CreateScalesAttr(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * joints))
    rotations = anim.CreateRotationsAttr()
    for t in times:
        turns = [math.radians(SWAY_DEGREES * math.sin(0.7 * t + 0.5 * k)) for k in range(joints)]
        rotations.Set(Vt.QuatfArray([Gf.Quatf(math.cos(a / 2), 0, 0, math.sin(a / 2)) for a in turns]), Usd.TimeCode(t))
    binding = UsdSkel.BindingAPI.Apply(root.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skeleton.GetPath()])
    binding.CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    positions, quads, normals = tube(points)
    mesh = UsdGeom.Mesh.Define(stage, "/Root/Tube")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(positions))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(quads), 4, np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(quads.ravel().astype(np.int32)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateDisplayColorAttr([Gf.Vec3f(0.8, 0.5, 0.3)])
    if authored_normals:
        mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(normals))
        mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    # the INFLUENCES joints nearest along the tube, weighted by closeness and normalised
    distance = np.abs(positions[:, 1:2] - np.arange(joints)[None] * length) / length
    nearest = np.argsort(distance, axis=1, kind="stable")[:, :INFLUENCES]
    weights = np.maximum(1.0 - np.take_along_axis(distance, nearest, axis=1) / INFLUENCES, 0.0)
    weights /= weights.sum(axis=1, keepdims=True)
    mesh_binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    mesh_binding.CreateJointIndicesPrimvar(False, INFLUENCES).Set(Vt.IntArray.FromNumpy(nearest.ravel().astype(np.int32)))
    mesh_binding.CreateJointWeightsPrimvar(False, INFLUENCES).Set(Vt.FloatArray.FromNumpy(weights.ravel().astype(np.float32)))
    mesh_binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))
    stage.GetRootLayer().Save()


def write_cpu_baseline(skinned: Path, path: Path, times: list[float]) -> tuple[Usd.Stage, Skin, np.ndarray]:
    """The skinned stage with its tube's points skinned in numpy at every time and time-sampled
    into a plain mesh; returns the skinned stage (held open), the Skin and the rest points that
    skinning used."""
    stage = Usd.Stage.Open(str(skinned))
    tube_prim = stage.GetPrimAtPath("/Root/Tube")
    skin = SkinFinder().find(tube_prim)
    assert skin is not None  # write_skinned binds it
    rest = np.asarray(UsdGeom.Mesh(tube_prim).GetPointsAttr().Get(), np.float64)
    posed = {t: skin.points(rest, Usd.TimeCode(t), Warnings()) for t in times}
    layer = Sdf.Layer.CreateNew(str(path))
    layer.TransferContent(stage.Flatten())
    baked = Usd.Stage.Open(layer)
    baked.GetPrimAtPath("/Root").SetTypeName("Xform")
    mesh = baked.GetPrimAtPath("/Root/Tube")
    mesh.RemoveAPI(UsdSkel.BindingAPI)
    for name in ("primvars:skel:jointIndices", "primvars:skel:jointWeights", "primvars:skel:geomBindTransform"):
        mesh.RemoveProperty(name)
    points = UsdGeom.Mesh(mesh).GetPointsAttr()
    for t, values in posed.items():
        points.Set(Vt.Vec3fArray.FromNumpy(values.astype(np.float32)), Usd.TimeCode(t))
    baked.GetRootLayer().Save()
    return stage, skin, rest


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=100000)
    parser.add_argument("--joints", type=int, default=12)
    parser.add_argument("--repeat", type=int, default=5, help="interleaved frames per variant (median)")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=360)
    args = parser.parse_args()
    if args.points < 2 * SEGMENTS or args.joints < INFLUENCES or args.repeat < 1:
        parser.error(f"--points at least {2 * SEGMENTS}, --joints at least {INFLUENCES}, --repeat positive")
    times = [float(t) for t in range(args.repeat + 1)]  # 0: warm-up
    engine = RenderEngine()
    parts = ("animate.evaluate", "animate.sync", "animate.skin")
    samples: dict[str, list[tuple[float, ...]]] = {}
    with tempfile.TemporaryDirectory() as folder:
        scenes = {"gpu": Path(folder) / "skinned.usdc", "gpu authored": Path(folder) / "authored.usdc"}
        write_skinned(scenes["gpu"], args.points, args.joints, times, authored_normals=False)
        write_skinned(scenes["gpu authored"], args.points, args.joints, times, authored_normals=True)
        scenes["cpu"] = Path(folder) / "cpu.usdc"
        _stage, skin, rest = write_cpu_baseline(scenes["gpu"], scenes["cpu"], times)

        def frame(variant: str, t: float) -> tuple[float, ...]:
            skinning_ms = 0.0
            if variant == "cpu":  # what the loader did for a skinned mesh before the frame's rebuild
                start = time.perf_counter()
                skin.points(rest, Usd.TimeCode(t), Warnings())
                skinning_ms = (time.perf_counter() - start) * 1e3
            stats = engine.render(str(scenes[variant]), RenderOptions(width=args.width, height=args.height,
                                                                     reflections="none", time=t)).stats
            animate = stats["phases_ms"]["animate"] + skinning_ms
            return (stats["frame_ms"] + skinning_ms, animate, *(stats["parts_ms"].get(p, 0.0) for p in parts), skinning_ms)

        order = ("cpu", "gpu", "gpu authored")
        triangles = {variant: engine.render(str(scenes[variant]), RenderOptions(width=args.width, height=args.height,
                                                                               reflections="none", time=0.0)).stats["triangles"]
                     for variant in order}
        for t in times[1:]:
            for variant in order:
                samples.setdefault(variant, []).append(frame(variant, t))
    print(f"$ .venv/bin/python bench/skinning.py --points {args.points} --joints {args.joints} --repeat {args.repeat} "
          f"--width {args.width} --height {args.height}")
    print(f"{engine.gl_renderer}; {args.width}x{args.height}, 4x MSAA, reflections none, one DistantLight (shadowed); "
          f"{len(rest)} points, {triangles['gpu']} triangles, {args.joints} joints, {INFLUENCES} influences a point; "
          f"medians of {args.repeat} interleaved frames, each at a new time")
    print("| variant | frame ms | animate ms | animate.evaluate | animate.sync | animate.skin | numpy skinning |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    median = {}
    for variant in order:
        median[variant] = [statistics.median(row[k] for row in samples[variant]) for k in range(6)]
        print(f"| {variant} | " + " | ".join(f"{v:.1f}" for v in median[variant]) + " |")
    print(f"cpu / gpu: frame {median['cpu'][0] / median['gpu'][0]:.2f}x, animate {median['cpu'][1] / median['gpu'][1]:.2f}x; "
          f"cpu / gpu authored: frame {median['cpu'][0] / median['gpu authored'][0]:.2f}x, "
          f"animate {median['cpu'][1] / median['gpu authored'][1]:.2f}x")


if __name__ == "__main__":
    main()
