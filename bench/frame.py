"""Frame time per phase of the bundled scenes, measured in one process, side by side.

    .venv/bin/python bench/frame.py [--width 1280 --height 720 --repeat 5] [--spheres 60]

For each scene and reflection mode: the median over --repeat frames (after one warm-up frame) of
frame_ms and of each phase, the ratio of each mode's frame time to `none` on the same scene, and
the median frame time with every level of detail off (round gprims at 128 segments in frames,
captures and shadow maps: renderer/culling/lod.py), frames of both kinds interleaved. Besides
the bundled scenes, a generated one: --spheres mirror spheres in rings on a floor (0 skips it).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

os.environ.setdefault("EGL_PLATFORM", "surfaceless")
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade  # noqa: E402

from renderer.engine import RenderEngine  # noqa: E402
from renderer.options import RenderOptions  # noqa: E402

PHASES = ("animate", "capture", "shade", "readback")


def spheres_scene(folder: Path, count: int) -> Path:
    """`count` mirror spheres of radius 0.4 in five rings (radii 3 to 7) on a 40 x 40 floor, under a
    sun and a blue sky, seen from a camera 16 units away."""
    path = folder / f"spheres_{count}.usda"
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/World").GetPrim())
    material = UsdShade.Material.Define(stage, "/World/Mirror")
    shader = UsdShade.Shader.Define(stage, "/World/Mirror/Surface")
    shader.CreateIdAttr("UsdPreviewSurface")
    shader.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(1.0)
    shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.0)
    shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set((0.9, 0.9, 0.9))
    material.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    floor = UsdGeom.Plane.Define(stage, "/World/Floor")
    floor.CreateWidthAttr(40.0)
    floor.CreateLengthAttr(40.0)
    floor.CreateAxisAttr("Y")
    for k in range(count):
        ball = UsdGeom.Sphere.Define(stage, f"/World/Sphere{k:03d}")
        ball.CreateRadiusAttr(0.4)
        angle, ring = 2.0 * math.pi * k / count, 3.0 + k % 5
        UsdGeom.XformCommonAPI(ball).SetTranslate(Gf.Vec3d(ring * math.cos(angle), 0.5, ring * math.sin(angle)))
        UsdShade.MaterialBindingAPI.Apply(ball.GetPrim()).Bind(material)
    sun = UsdLux.DistantLight.Define(stage, "/World/Sun")
    sun.CreateIntensityAttr(3.0)
    sun.CreateNormalizeAttr(True)
    UsdGeom.XformCommonAPI(sun).SetRotate(Gf.Vec3f(-45.0, 30.0, 0.0))
    UsdLux.DomeLight.Define(stage, "/World/Sky").CreateColorAttr(Gf.Vec3f(0.4, 0.6, 1.0))
    camera = UsdGeom.Camera.Define(stage, "/World/Camera")
    UsdGeom.XformCommonAPI(camera).SetTranslate(Gf.Vec3d(0.0, 6.0, 16.0))
    UsdGeom.XformCommonAPI(camera).SetRotate(Gf.Vec3f(-20.0, 0.0, 0.0))
    stage.GetRootLayer().Save()
    return path


@contextmanager
def full_detail(engine: RenderEngine):
    """Every round gprim at its finest level in frames, captures and shadow maps for the block."""
    kept = engine.max_sagitta_pixels, engine.capture.max_sagitta_texels
    engine.max_sagitta_pixels = engine.capture.max_sagitta_texels = 0.0
    try:
        yield
    finally:
        engine.max_sagitta_pixels, engine.capture.max_sagitta_texels = kept


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=720)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--scenes", default="reflections_showcase,stress")
    parser.add_argument("--modes", default="none,sky,parallax")
    parser.add_argument("--spheres", type=int, default=60, help="mirror spheres of the generated scene (0: none)")
    args = parser.parse_args()
    engine = RenderEngine()
    print(f"GL_RENDERER: {engine.gl_renderer}")
    print(f"command: .venv/bin/python bench/frame.py --width {args.width} --height {args.height} --repeat {args.repeat}"
          f" --spheres {args.spheres}\n")
    print("| scene | reflections | strategy | frame ms | " + " | ".join(f"{p} ms" for p in PHASES)
          + " | ratio to none | full detail ms | full detail / frame |")
    print("|---|---|---|---|" + "---|" * len(PHASES) + "---|---|---|")
    with tempfile.TemporaryDirectory() as folder:
        paths = {scene: REPO / "service" / "bundled_scenes" / f"{scene}.usda" for scene in args.scenes.split(",")}
        if args.spheres > 0:
            paths[f"{args.spheres} spheres"] = spheres_scene(Path(folder), args.spheres)
        for scene, path in paths.items():
            baseline = None
            for mode in args.modes.split(","):
                options = RenderOptions(width=args.width, height=args.height, reflections=mode, time=6.0)
                runs, full_runs = [], []
                for k in range(args.repeat + 1):  # the first round warms both up
                    run = engine.render(str(path), options).stats
                    with full_detail(engine):
                        full = engine.render(str(path), options).stats
                    if k:
                        runs.append(run)
                        full_runs.append(full)
                frame = statistics.median(r["frame_ms"] for r in runs)
                full_frame = statistics.median(r["frame_ms"] for r in full_runs)
                phases = [statistics.median(r["phases_ms"][p] for r in runs) for p in PHASES]
                baseline = baseline or frame
                print(f"| {scene} | {mode} | {runs[-1]['strategy']} | {frame:.1f} | "
                      + " | ".join(f"{v:.1f}" for v in phases)
                      + f" | {frame / baseline:.2f} | {full_frame:.1f} | {full_frame / frame:.2f} |", flush=True)
            engine.evict(str(path))
    engine.close()


if __name__ == "__main__":
    main()
