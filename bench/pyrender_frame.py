"""A 1280x720 frame of the bundled stress scene (reflections none, 4x MSAA, its DistantLight) against
pyrender and against a floor, side by side in one run.

    .venv/bin/python bench/pyrender_frame.py [--width 1280 --height 720 --repeat 7 --time 6]

- ours: RenderEngine.render wall time (evaluation to readback of the resolved colour);
- pyrender: bench/pyrender_harness.py in bench/.pyrender-venv, a venv this script makes with
  `pip install pyrender` (as a user installs it), PYOPENGL_PLATFORM=egl, rendering the same
  world-space triangles exported through the project's loader (renderer.scene), the same camera
  and DistantLight, 4x MSAA (pyrender's own), colour and depth read back;
- floor: on the engine's context, one depth-only pass of the frame's draws into a 4x MSAA target
  plus one full-screen pass of the frame's forward program, resolved and read back;
- visibility, gbuffer: the least a visibility buffer or a deferred G-buffer could cost (Floor's
  docstring): the draws in view write depth and ids or normals, one full-screen pass fetches each
  pixel's triangle or reads its normal, one shades it.
Frames of the three are interleaved and each figure is the median of --repeat; the machine is
shared, so read the ratios, not the absolute times.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
import venv
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("EGL_PLATFORM", "surfaceless")
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import moderngl  # noqa: E402
import numpy as np  # noqa: E402

from renderer.camera import boxes_in_view, camera_view, frame_size, look_at_inverse  # noqa: E402
from renderer.engine import RenderEngine  # noqa: E402
from renderer.gl.constants import INSTANCE_BINDING, CaptureTarget  # noqa: E402
from renderer.gl.uniforms import gl_matrix, set_uniform  # noqa: E402
from renderer.gpu_scene import VERTEX_FORMAT, upload_geometry  # noqa: E402
from renderer.options import RenderOptions  # noqa: E402
from renderer.passes.frame import FrameTarget  # noqa: E402
from renderer.scene.types import MeshGeometry  # noqa: E402
from renderer.shading.draws import CaptureDraw  # noqa: E402
from renderer.shading.instances import Group, InstanceRows, StreamBuffer, depth_key, grouped, instanced_commands  # noqa: E402
from renderer.shading.programs import ForwardPass  # noqa: E402

STRESS = REPO / "service" / "bundled_scenes" / "stress.usda"
FLOATS_PER_VERTEX = sum(int(f[:-1]) for f in VERTEX_FORMAT.split())
PYRENDER_VENV = REPO / "bench" / ".pyrender-venv"


def pyrender_python() -> Path:
    """bench/.pyrender-venv's python, the venv made and pyrender installed on first use."""
    python = PYRENDER_VENV / "bin" / "python"
    if not python.exists():
        venv.create(PYRENDER_VENV, with_pip=True)
        subprocess.run([str(python), "-m", "pip", "install", "-q", "pyrender"], check=True)
    return python


def export(engine: RenderEngine, options: RenderOptions, path: Path) -> None:
    """The frame's meshes in world space (as renderer.scene loaded them), camera and DistantLight."""
    frame = engine.load(str(STRESS)).stage.evaluate(options.time)
    camera = engine._camera(frame, None)
    width, height = frame_size(camera, options.width, options.height)
    view = camera_view(camera, width, height, options.conform)
    arrays: dict[str, np.ndarray] = {}
    for k, item in enumerate(frame.items):
        geometry = frame.geometries[item.geometry_key]
        arrays |= {f"positions{k}": geometry.positions, f"normals{k}": geometry.normals,
                   f"indices{k}": geometry.indices, f"world{k}": np.asarray(item.world, np.float64),
                   f"color{k}": np.asarray(item.material.diffuse, np.float64)}
    sun = next(light for light in frame.lights if light.type == "distant")
    light_world = look_at_inverse(np.zeros(3), np.asarray(sun.direction, np.float64), np.array([0.0, 1.0, 0.0]))
    np.savez(path, count=len(frame.items), size=np.array([width, height]),
             yfov=2.0 * np.arctan(1.0 / float(view.projection[1, 1])), near=camera.near, far=camera.far,
             camera_world=np.linalg.inv(view.view.astype(np.float64)), light_world=light_world,
             light_intensity=float(max(sun.radiance)), **arrays)


ID_VERTEX = """#version 430
#extension GL_ARB_shader_draw_parameters : require
in vec3 in_position;
in mat4 in_model;  // the instance row as attributes, as the frame's programs read it
uniform mat4 u_viewProj;
flat out uint row;
void main() {
    row = uint(gl_BaseInstanceARB + gl_InstanceID);
    gl_Position = u_viewProj * (in_model * vec4(in_position, 1.0));
}
"""
ID_FRAGMENT = """#version 430
flat in uint row;
out uvec2 id;
void main() { id = uvec2(row + 1u, uint(gl_PrimitiveID)); }  // 0: nothing drawn
"""
GBUFFER_VERTEX = """#version 430
in vec3 in_position;
in vec3 in_normal;
in mat4 in_model;
in mat3 in_normalMatrix;
uniform mat4 u_viewProj;
out vec3 normal;
void main() {
    normal = in_normalMatrix * in_normal;
    gl_Position = u_viewProj * (in_model * vec4(in_position, 1.0));
}
"""
GBUFFER_FRAGMENT = """#version 430
in vec3 normal;
out vec4 gbuffer;
void main() { gbuffer = vec4(normalize(normal), 1.0); }
"""
GBUFFER_READ_FRAGMENT = """#version 430
uniform sampler2DMS u_gbuffer;
out vec4 color;
void main() { color = texelFetch(u_gbuffer, ivec2(gl_FragCoord.xy), 0); }
"""
# The resolve's attribute fetch: sample 0's triangle from the scene's vertices and indices, its
# world corners, the eye ray's barycentrics at the pixel centre, the interpolated normal.
RECONSTRUCT_VERTEX = """#version 430
void main() { gl_Position = vec4(vec2((gl_VertexID << 1) & 2, gl_VertexID & 2) * 2.0 - 1.0, 0.0, 1.0); }
"""
RECONSTRUCT_FRAGMENT = f"""#version 430
struct Instance {{ mat4 model; mat4 normalMatrix; }};
layout(std430, binding = {INSTANCE_BINDING}) readonly buffer Instances {{ Instance instances[]; }};
layout(std430, binding = {INSTANCE_BINDING + 1}) readonly buffer Vertices {{ float vertices[]; }};
layout(std430, binding = {INSTANCE_BINDING + 2}) readonly buffer Indices {{ uint indices[]; }};
layout(std430, binding = {INSTANCE_BINDING + 3}) readonly buffer Rows {{ uint indexBase[]; }};
uniform usampler2DMS u_ids;
uniform mat4 u_inverseViewProj;
uniform vec2 u_size;
out vec4 color;
vec3 fetch(uint v, uint offset) {{
    uint k = v * {FLOATS_PER_VERTEX}u + offset;
    return vec3(vertices[k], vertices[k + 1u], vertices[k + 2u]);
}}
void main() {{
    uvec2 id = texelFetch(u_ids, ivec2(gl_FragCoord.xy), 0).xy;
    if (id.x == 0u) {{ color = vec4(0.0); return; }}
    Instance instance = instances[id.x - 1u];
    uint base = indexBase[id.x - 1u] + 3u * id.y;
    uint i0 = indices[base], i1 = indices[base + 1u], i2 = indices[base + 2u];
    vec3 p0 = (instance.model * vec4(fetch(i0, 0u), 1.0)).xyz;
    vec3 e1 = (instance.model * vec4(fetch(i1, 0u), 1.0)).xyz - p0;
    vec3 e2 = (instance.model * vec4(fetch(i2, 0u), 1.0)).xyz - p0;
    vec2 ndc = gl_FragCoord.xy / u_size * 2.0 - 1.0;
    vec4 near = u_inverseViewProj * vec4(ndc, -1.0, 1.0), far = u_inverseViewProj * vec4(ndc, 1.0, 1.0);
    vec3 origin = near.xyz / near.w, dir = far.xyz / far.w - origin;
    vec3 q = cross(dir, e2), s = origin - p0, r = cross(s, e1);
    float inv = 1.0 / dot(e1, q), u = dot(s, q) * inv, v = dot(dir, r) * inv;
    vec3 n = (1.0 - u - v) * fetch(i0, 3u) + u * fetch(i1, 3u) + v * fetch(i2, 3u);
    color = vec4(normalize(mat3(instance.normalMatrix) * n) * 0.5 + 0.5, 1.0);
}}
"""


class Floor:
    """One depth-only pass of the frame's draws plus one full-screen pass of its forward program.
    The two ways of shading each pixel once, at their least cost (edge pixels' other samples,
    materials from a table and the resolve's compositing are not counted), on the draws in view
    (the frame's frustum culling), into 4x MSAA targets:
    - `visibility`: the draws write depth and a (draw, triangle) id per sample (RG32UI), a
      full-screen pass fetches each pixel's triangle (sample 0's) from one buffer of the scene's
      vertices and indices and interpolates its normal at the pixel centre;
    - `gbuffer` (deferred): the draws write depth and their interpolated normal (RGBA16F), a
      full-screen pass reads it back (sample 0);
    then the same full-screen pass of the forward program shades each pixel once."""

    def __init__(self, engine: RenderEngine, options: RenderOptions, scheme: str = "floor"):
        self.engine, self.options, self.scheme = engine, options, scheme
        self.loaded = engine.load(str(STRESS))
        self.frame = self.loaded.stage.evaluate(options.time)
        self.loaded.gpu.sync(self.frame)
        camera = engine._camera(self.frame, None)
        self.width, self.height = frame_size(camera, options.width, options.height)
        self.view = camera_view(camera, self.width, self.height, options.conform)
        self.target = FrameTarget(engine.ctx, self.width, self.height, options.msaa)
        # a quad covering the screen at mid depth, in world space
        corners = np.array([[-1, -1, 0.5, 1], [1, -1, 0.5, 1], [1, 1, 0.5, 1], [-1, 1, 0.5, 1]], np.float64)
        world = corners @ np.linalg.inv(self.view.view_projection.astype(np.float64)).T
        positions = (world[:, :3] / world[:, 3:]).astype(np.float32)
        normal = -np.asarray(self.view.view[2, :3], np.float32)
        quad_mesh = MeshGeometry("<floor-quad>", positions, np.tile(normal, (4, 1)), np.array([[0, 1, 2], [0, 2, 3]], np.uint32),
                            bounds_min=positions.min(0), bounds_max=positions.max(0))
        self.quad = upload_geometry(engine.ctx, quad_mesh)
        self.quad_item = replace(self.frame.items[0], world=np.eye(4, dtype=np.float32))
        self.rows = InstanceRows(engine.ctx)
        self.commands = StreamBuffer(engine.ctx)
        self.quad_commands = StreamBuffer(engine.ctx)
        items = self.frame.items
        if scheme != "floor":
            in_view = boxes_in_view(self.view.view_projection, np.array([i.world_bounds_min for i in items]),
                                    np.array([i.world_bounds_max for i in items]))
            items = [item for item, seen in zip(items, in_view) if seen]
        textures = self.loaded.gpu.texture
        draws = [CaptureDraw(item, self.loaded.gpu.geometries[item.geometry_key], []) for item in items]
        self.draws, self.groups = grouped(draws, lambda d: depth_key(d, textures), lambda d: False)  # instanced, as the frame
        ctx = engine.ctx
        self.owned: list = []
        self.scene_buffers: list[moderngl.Buffer] = []
        if scheme != "floor":
            visibility = scheme == "visibility"
            self.ids = ctx.texture((self.width, self.height), 2 if visibility else 4, samples=options.msaa,
                                   dtype="u4" if visibility else "f2")
            self.id_fbo = ctx.framebuffer([self.ids], self.target.depth)
            self.id_program = ctx.program(vertex_shader=ID_VERTEX if visibility else GBUFFER_VERTEX,
                                          fragment_shader=ID_FRAGMENT if visibility else GBUFFER_FRAGMENT)
            self.reconstruct = ctx.program(vertex_shader=RECONSTRUCT_VERTEX,
                                           fragment_shader=RECONSTRUCT_FRAGMENT if visibility else GBUFFER_READ_FRAGMENT)
            self.reconstruct_vao = ctx.vertex_array(self.reconstruct, [])
            self.scene_buffers = self._scene_buffers() if visibility else []
            self.owned = [self.id_fbo, self.ids, self.id_program, self.reconstruct_vao, self.reconstruct, *self.scene_buffers]

    def _scene_buffers(self) -> list[moderngl.Buffer]:
        """Every drawn geometry's vertices and indices in one buffer each (indices offset by their
        geometry's first vertex) and each row's first index."""
        vertices, indices, first_index, row_base, seen = [], [], 0, [], {}
        for draw in self.draws:
            geometry = draw.geometry
            if id(geometry) not in seen:
                seen[id(geometry)] = first_index
                base = sum(len(v) for v in vertices) // FLOATS_PER_VERTEX
                vertices.append(np.frombuffer(geometry.vbo.read(), np.float32))
                indices.append(np.frombuffer(geometry.ibo.read(), np.uint32) + np.uint32(base))
                first_index += len(indices[-1])
            row_base.append(seen[id(geometry)])
        ctx = self.engine.ctx
        return [ctx.buffer(np.concatenate(vertices).tobytes()), ctx.buffer(np.concatenate(indices).tobytes()),
                ctx.buffer(np.array(row_base, np.uint32).tobytes())]

    def render(self) -> None:
        ctx, engine = self.engine.ctx, self.engine
        fbo = self.target.fbo if self.scheme == "floor" else self.id_fbo
        fbo.use()
        ctx.viewport = (0, 0, self.width, self.height)
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.enable(moderngl.CULL_FACE)
        textures = self.loaded.gpu.texture
        draws, groups = self.draws, self.groups
        self.rows.upload([d.item for d in draws])
        commands = self.commands.write(
            instanced_commands(groups, [draws[g.first].geometry.triangle_count for g in groups]).tobytes())
        program = engine.shadow.programs.get(CaptureTarget.FRAME, None) if self.scheme == "floor" else self.id_program
        set_uniform(program, "u_viewProj", gl_matrix(self.view.view_projection))
        for index, group in enumerate(groups):
            draws[group.first].geometry.vao(ctx, program, self.rows.buffer).render_indirect(commands, moderngl.TRIANGLES, count=1, first=index)
        ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        if self.scheme != "floor":
            self.target.resolve_fbo.use()
            for binding, buffer in enumerate(self.scene_buffers, INSTANCE_BINDING + 1):
                buffer.bind_to_storage_buffer(binding)
            self.ids.use(0)
            set_uniform(self.reconstruct, "u_ids", 0)
            set_uniform(self.reconstruct, "u_gbuffer", 0)
            set_uniform(self.reconstruct, "u_size", (float(self.width), float(self.height)))
            set_uniform(self.reconstruct, "u_inverseViewProj", gl_matrix(np.linalg.inv(self.view.view_projection.astype(np.float64))))
            self.reconstruct_vao.render(moderngl.TRIANGLES, vertices=3)
        self.target.fbo.use()
        env = engine._environment(self.loaded, self.frame, self.view.eye, None)
        shading = ForwardPass(engine.forward, env, CaptureTarget.FRAME, "none", self.options.lighting, None)
        shading.set("u_viewProj", gl_matrix(self.view.view_projection))
        program = shading.bind(self.quad_item, False, textures, engine.dummy, [])
        self.rows.upload([self.quad_item])
        quad = self.quad_commands.write(instanced_commands([Group(0, 1)], [self.quad.triangle_count]).tobytes())
        self.quad.vao(ctx, program, self.rows.buffer).render_indirect(quad, moderngl.TRIANGLES, count=1, first=0)
        ctx.copy_framebuffer(self.target.resolve_fbo, self.target.fbo)
        self.target.read()

    def release(self) -> None:
        for owned in (*self.owned, self.quad, self.target, self.rows, self.commands, self.quad_commands):
            owned.release()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=720)
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--time", type=float, default=6.0)
    args = parser.parse_args()
    options = RenderOptions(width=args.width, height=args.height, reflections="none", msaa=4, time=args.time)
    engine = RenderEngine()
    python = pyrender_python()
    with tempfile.TemporaryDirectory() as folder:
        scene = Path(folder) / "stress_triangles.npz"
        export(engine, options, scene)
        harness = subprocess.Popen([str(python), str(REPO / "bench" / "pyrender_harness.py"), str(scene)],
                                   stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                   env={**os.environ, "PYOPENGL_PLATFORM": "egl"})
        assert harness.stdin is not None and harness.stdout is not None
        assert harness.stdout.readline().strip() == "ready"
        bounds = {scheme: Floor(engine, options, scheme) for scheme in ("floor", "visibility", "gbuffer")}

        def pyrender_frame() -> float:
            harness.stdin.write("frame\n")
            harness.stdin.flush()
            return float(harness.stdout.readline())

        def ours() -> float:
            start = time.perf_counter()
            engine.render(str(STRESS), options)
            return (time.perf_counter() - start) * 1e3

        def timed(bound: Floor) -> float:
            start = time.perf_counter()
            bound.render()
            engine.ctx.finish()
            return (time.perf_counter() - start) * 1e3

        frames = {"ours": ours, "pyrender": pyrender_frame,
                  **{scheme: (lambda bound=bound: timed(bound)) for scheme, bound in bounds.items()}}
        runs: dict[str, list[float]] = {name: [] for name in frames}
        for run in frames.values():  # warm-up: compilation, first uploads
            run()
        for _ in range(args.repeat):
            for name, run in frames.items():
                runs[name].append(run())
        harness.stdin.close()
        harness.wait()
        for bound in bounds.values():
            bound.release()
    median = {name: statistics.median(values) for name, values in runs.items()}
    triangles = engine.render(str(STRESS), options).stats["triangles"]
    print(f"stress.usda {args.width}x{args.height}, reflections none, 4x MSAA, {triangles} triangles, "
          f"medians of {args.repeat} interleaved frames ({engine.gl_renderer})")
    for name, ms in median.items():
        print(f"  {name:9s} {ms:8.1f} ms")
    print(f"  pyrender / ours {median['pyrender'] / median['ours']:.2f}x (target >= 3)")
    print(f"  ours / floor    {median['ours'] / median['floor']:.2f}x (target <= 2)")
    for scheme in ("visibility", "gbuffer"):
        print(f"  pyrender / {scheme} bound {median['pyrender'] / median[scheme]:.2f}x, ours / it "
              f"{median['ours'] / median[scheme]:.2f}x (shading each pixel once, at its least cost)")
    probe_figures(engine, args)
    engine.close()


def probe_figures(engine: RenderEngine, args) -> None:
    """The same frame with the scene's probe (256^2, probe reflections): how much of the frame its
    named phases cover, and capture against the probe's six faces plus the shadow maps, the faces
    captured every frame (what they hold forgotten first: ProbeSystem.forget_kept); then the same at
    a new time code each frame (--time, + 1, + 2 ...: the spheres move, so the faces, the shadow
    map and the probe's chain are made anew every frame), the same frame with lighting lights+probes
    (the probe's SH9 made every frame too), and the same frame as it runs, its faces kept."""
    options = RenderOptions(width=args.width, height=args.height, reflections="probes", msaa=4, time=args.time,
                            probe_size=256, strategy="gs")
    probes = engine.load(str(STRESS)).probes

    def captured(opts: RenderOptions) -> dict:
        probes.forget_kept()
        return engine.render(str(STRESS), opts).stats

    engine.render(str(STRESS), options)  # compilation
    still = [captured(options) for _ in range(args.repeat)]
    moving = [engine.render(str(STRESS), replace(options, time=args.time + 1.0 + k)).stats for k in range(args.repeat)]
    sh_options = replace(options, lighting="lights+probes")
    engine.render(str(STRESS), sh_options)  # compilation
    with_sh = [captured(sh_options) for _ in range(args.repeat)]
    kept = [engine.render(str(STRESS), options).stats for _ in range(args.repeat)]

    def median(runs, pick) -> float:
        return statistics.median(pick(stats) for stats in runs)

    frame = median(still, lambda s: s["wall_ms"])
    named = median(still, lambda s: sum(ms for name, ms in s["phases_ms"].items() if name != "load"))
    print(f"with its probe at 256^2 (gs, reflections probes), medians of {args.repeat}:")
    print(f"  frame {frame:.1f} ms, named phases {named:.1f} ms ({100 * named / frame:.1f} % of the frame)")
    for title, runs in (("the same frame", still), ("a new time code each frame", moving),
                        ("the same frame, lighting lights+probes", with_sh)):
        capture = median(runs, lambda s: s["phases_ms"]["capture"])
        faces = median(runs, lambda s: s["parts_ms"]["capture.probe_faces"] + s["parts_ms"]["capture.shadow_maps"])
        prefilter = median(runs, lambda s: s["parts_ms"].get("capture.prefilter", 0.0))
        sh = median(runs, lambda s: s["parts_ms"].get("capture.sh", 0.0))
        print(f"  {title}: capture {capture:.1f} ms / (six faces + shadow maps {faces:.1f} ms) = {capture / faces:.2f}x "
              f"(target <= 1.5; capture.prefilter {prefilter:.1f} ms, capture.sh {sh:.1f} ms of it)")
    print(f"  the same frame, faces kept: frame {median(kept, lambda s: s['wall_ms']):.1f} ms (captured: {frame:.1f}), "
          f"capture {median(kept, lambda s: s['phases_ms']['capture']):.1f} ms")


if __name__ == "__main__":
    main()
