"""How a mesh pass reads its draws' instance rows: as per-instance vertex attributes (divisor 1,
what frames, six-pass captures and shadow maps do: gpu_scene.py INSTANCE_ATTRIBUTES) against a
shader storage buffer row fetched per vertex (what layered captures do, and every pass did before).

    .venv/bin/python bench/instance_fetch.py [--width 1280 --height 720 --repeat 7]

Both draw the bundled stress scene's draws in view at time 6 (one instanced call per group, as the
frame does) into a 4x MSAA depth + RGBA16F target with the same vertex shader math, world position
and normal from the row, and a fragment shader writing the normal; only where the row comes from
differs. Also at 64x36, where the pixels cost next to nothing and what is left is vertex work.
The two alternate --repeat times; medians and their ratio are printed.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("EGL_PLATFORM", "surfaceless")
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "bench"))

import moderngl  # noqa: E402
from pyrender_frame import GBUFFER_FRAGMENT, GBUFFER_VERTEX, Floor  # noqa: E402

from renderer.engine import RenderEngine  # noqa: E402
from renderer.gl.constants import INSTANCE_BINDING  # noqa: E402
from renderer.gl.uniforms import gl_matrix, set_uniform  # noqa: E402
from renderer.options import RenderOptions  # noqa: E402
from renderer.shading.instances import instanced_commands  # noqa: E402

# The row as attributes is the G-buffer bound's vertex shader (pyrender_frame.py GBUFFER_VERTEX);
# the same math with the row from the storage buffer:
STORAGE = f"""#version 430
#extension GL_ARB_shader_draw_parameters : require
in vec3 in_position;
in vec3 in_normal;
struct Instance {{ mat4 model; mat4 normalMatrix; }};
layout(std430, binding = {INSTANCE_BINDING}) readonly buffer Instances {{ Instance instances[]; }};
uniform mat4 u_viewProj;
out vec3 normal;
void main() {{
    Instance instance = instances[gl_BaseInstanceARB + gl_InstanceID];
    normal = mat3(instance.normalMatrix) * in_normal;
    gl_Position = u_viewProj * (instance.model * vec4(in_position, 1.0));
}}
"""


def measure(engine: RenderEngine, width: int, height: int, repeat: int) -> dict[str, float]:
    """Median ms of one pass per way of reading the rows, interleaved."""
    bound = Floor(engine, RenderOptions(width=width, height=height, reflections="none", msaa=4, time=6.0), "gbuffer")
    ctx, draws, groups = engine.ctx, bound.draws, bound.groups
    programs = {name: ctx.program(vertex_shader=source, fragment_shader=GBUFFER_FRAGMENT)
                for name, source in (("attributes", GBUFFER_VERTEX), ("storage buffer", STORAGE))}

    def draw(program: moderngl.Program) -> float:
        start = time.perf_counter()
        bound.id_fbo.use()
        ctx.viewport = (0, 0, bound.width, bound.height)
        bound.id_fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        bound.rows.upload([d.item for d in draws])  # bound as the storage buffer too
        set_uniform(program, "u_viewProj", gl_matrix(bound.view.view_projection))
        commands = bound.commands.write(
            instanced_commands(groups, [draws[g.first].geometry.triangle_count for g in groups]).tobytes())
        for index, group in enumerate(groups):
            vao = draws[group.first].geometry.vao(ctx, program, bound.rows.buffer)
            vao.render_indirect(commands, moderngl.TRIANGLES, count=1, first=index)
        ctx.finish()
        return (time.perf_counter() - start) * 1e3

    runs: dict[str, list[float]] = {name: [] for name in programs}
    for program in programs.values():  # warm-up: compilation, vertex arrays
        draw(program)
    for _ in range(repeat):
        for name, program in programs.items():
            runs[name].append(draw(program))
    for program in programs.values():
        program.release()
    bound.release()
    return {name: statistics.median(values) for name, values in runs.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=720)
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    engine = RenderEngine()
    print(f"{engine.gl_renderer}; stress.usda at time 6, the draws in view, 4x MSAA, medians of {args.repeat}")
    print("| size | attributes ms | storage buffer ms | storage / attributes |")
    print("| --- | ---: | ---: | ---: |")
    for width, height in ((args.width, args.height), (64, 36)):
        ms = measure(engine, width, height, args.repeat)
        print(f"| {width}x{height} | {ms['attributes']:.1f} | {ms['storage buffer']:.1f} | "
              f"{ms['storage buffer'] / ms['attributes']:.2f}x |")
    engine.close()


if __name__ == "__main__":
    main()
