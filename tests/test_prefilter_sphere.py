"""A rough metal sphere in a closed box of emissive checkered walls, its probe at the sphere's centre
with the box as proxy, rendered with reflections `parallax` (64^2 probe, 96^2 frame), against numpy:

- exact: for each sphere pixel, the GGX lobe (alpha = roughness^2, Schlick Fresnel, height-correlated
  Smith; SPEC §3) integrated by importance sampling (1024 jittered samples) with rays from the
  surface point to the walls: the local answer a single box-projected probe cannot give;
- split sum: the reference chain of the probe's own level 0 (level m the dense GGX convolution of
  tests/ggx_reference.py at roughness m / (M - 1) on (n >> m)^2 texels) read along the box-projected
  R' = hit - capture position at lod = roughness (M - 1), times the environment BRDF table's F0 A + B;
- continuous (printed only): the convolution at the sphere's own roughness along R', no chain.

At roughness 0.15 and 0.35 the frame scores within 1 dB of the split sum against the exact answer,
and >= 40 dB against the split sum itself; planted mistakes in the prefilter or in the lookup fail."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest

import probe_scenes as ps
from conftest import save_failure_images
from ggx_reference import PREFILTER_MISTAKES, ggx_convolution, planted_prefilter, prefilter_reference, psnr
from renderer.capture.prefilter import Prefilter, level_roughness
from renderer.cubemap.layouts import sample_cubemap
from renderer.options import RenderOptions
from renderer.probes.system import ProbeGpu
from renderer.shading.brdf_lut import environment_brdf_table

pytestmark = pytest.mark.gl

SIZE = 96  # frame side, pixels
PROBE_SIZE = 64
ROOM = (np.array([-3.0, -2.0, -3.0]), np.array([3.0, 3.0, 4.0]))
CELL = 1.0
WALLS = {"WallNegX": ((1.6, 0.3, 0.2), (0.2, 0.05, 0.05)), "WallPosX": ((0.2, 1.2, 0.3), (0.05, 0.2, 0.05)),
         "Floor": ((0.9, 0.9, 0.9), (0.1, 0.1, 0.1)), "Ceiling": ((2.0, 1.8, 1.2), (0.3, 0.3, 0.2)),
         "WallNegZ": ((0.2, 0.4, 1.6), (0.05, 0.05, 0.2)), "WallPosZ": ((1.2, 0.8, 0.2), (0.2, 0.1, 0.05))}
CENTRE, RADIUS = np.array([0.0, 0.0, 0.0]), 1.0
F0 = (0.95, 0.8, 0.55)  # a metal's diffuseColor; F90 = 1
EYE = (0.9, 0.7, 2.9)
EXACT_SAMPLES = 32  # per side of the jittered grid of GGX samples per pixel
ROUGHNESSES = (0.15, 0.35)
MIN_PSNR = 40.0  # dB: the frame against the split sum, the bar every level of the chain meets
MAX_LOSS = 1.0  # dB: frame vs exact at most this far below split sum vs exact


def sphere_scene(folder, roughness: float) -> tuple[str, ps.Pinhole]:
    stage = ps.new_stage(folder / f"checker_room_{roughness}.usda")
    ps.checker_room(stage, "/World/Room", *ROOM, CELL, WALLS)
    ps.sphere(stage, "/World/Ball", CENTRE, RADIUS, ps.mirror_material(stage, "/World/Looks/Metal", roughness, F0))
    local_room = tuple(corner - CENTRE for corner in ROOM)
    ps.probe(stage, "/World/Probe", CENTRE, box=local_room, influence=(local_room[0] - 1.0, local_room[1] + 1.0),
             resolution=PROBE_SIZE, owner="/World/Ball")
    camera = ps.look_at_camera(stage, "/World/Camera", EYE, CENTRE, focal=30.0)
    return ps.save(stage), camera


def ggx_lobe(normals: np.ndarray, views: np.ndarray, roughness: float, rng: np.random.Generator):
    """Importance samples of f (n.l) for each pixel (K, 3 normals and views): directions l
    (K, S, 3) and weights F G_vis (K, S, 3), G_vis = V 4 (n.l)(v.h)/(n.h), h drawn with pdf
    D(h)(n.h) on a jittered S = EXACT_SAMPLES^2 grid, so that mean(weight L(l)) -> the integral."""
    alpha = roughness * roughness
    grid = (np.arange(EXACT_SAMPLES) + 0.5) / EXACT_SAMPLES
    u, v = (g.ravel() for g in np.meshgrid(grid, grid, indexing="ij"))
    jitter = (rng.random((len(normals), u.size, 2)) - 0.5) / EXACT_SAMPLES
    u, v = u + jitter[..., 0], v + jitter[..., 1]
    cos_h = np.sqrt((1.0 - v) / (1.0 + (alpha * alpha - 1.0) * v))
    sin_h = np.sqrt(1.0 - cos_h * cos_h)
    phi = 2.0 * np.pi * u
    up = np.where(np.abs(normals[:, 1:2]) < 0.999, np.array([[0.0, 1.0, 0.0]]), np.array([[1.0, 0.0, 0.0]]))
    tangent = np.cross(up, normals)
    tangent /= np.linalg.norm(tangent, axis=-1, keepdims=True)
    bitangent = np.cross(normals, tangent)
    half = ((sin_h * np.cos(phi))[..., None] * tangent[:, None] + (sin_h * np.sin(phi))[..., None] * bitangent[:, None]
            + cos_h[..., None] * normals[:, None])
    vo_h = np.sum(views[:, None] * half, axis=-1)
    light = 2.0 * vo_h[..., None] * half - views[:, None]
    no_l = np.sum(normals[:, None] * light, axis=-1)
    no_v = np.sum(normals * views, axis=-1)[:, None]
    a2 = alpha * alpha
    visibility = 0.5 / (no_l * np.sqrt(no_v * no_v * (1.0 - a2) + a2) + no_v * np.sqrt(no_l * no_l * (1.0 - a2) + a2))
    g_vis = np.where(no_l > 0.0, visibility * 4.0 * no_l * vo_h / cos_h, 0.0)
    fresnel = np.asarray(F0) + (1.0 - np.asarray(F0)) * ((1.0 - np.clip(vo_h, 0.0, 1.0)) ** 5)[..., None]
    return light, fresnel * g_vis[..., None]


def environment_brdf(no_v: np.ndarray, roughness: float) -> np.ndarray:
    """F0 A + F90 B (F90 = 1) with (A, B) read from the table as the shader does: bilinear at
    cell coordinates (n.v, roughness) (LUT_SIZE - 1)."""
    table = environment_brdf_table().astype(np.float64)
    size = table.shape[0]
    x, y = np.clip(no_v, 0.0, 1.0) * (size - 1), roughness * (size - 1)
    x0, y0 = np.minimum(np.floor(x).astype(int), size - 2), min(int(np.floor(y)), size - 2)
    fx, fy = (x - x0)[:, None], y - y0
    rows = table[y0] * (1.0 - fy) + table[y0 + 1] * fy
    ab = rows[x0] * (1.0 - fx) + rows[x0 + 1] * fx
    return np.asarray(F0) * ab[:, :1] + ab[:, 1:]


def reference_chain_lookup(level0: np.ndarray, directions: np.ndarray, roughness: float) -> np.ndarray:
    """(K, 3): the chain SPEC §3 defines, each level m >= 1 the dense GGX convolution of `level0` at
    roughness m / (M - 1) on its (n >> m)^2 texels, read along `directions` as the shader does:
    trilinear at lod = roughness (M - 1) (bilinear within a level, seamless at face edges)."""
    n = level0.shape[1]
    levels = int(n).bit_length()
    lod = roughness * (levels - 1)
    lower = min(int(np.floor(lod)), levels - 2)
    reads = []
    for m in (lower, lower + 1):
        faces = level0[..., :3] if m == 0 else prefilter_reference(level0[..., :3], level_roughness(m, levels), n >> m)[0]
        reads.append(sample_cubemap(faces, directions).astype(np.float64))
    return (1.0 - (lod - lower)) * reads[0] + (lod - lower) * reads[1]


@dataclass
class References:
    """The numpy answers for the sphere's pixels (K, 3), and the mask (SIZE, SIZE) that picks them."""

    exact: np.ndarray
    split_sum: np.ndarray  # the reference chain read along R', times the environment BRDF
    continuous: np.ndarray  # the convolution at the exact roughness along R' (no chain), likewise
    mask: np.ndarray


def render_sphere(engine, path: str) -> np.ndarray:
    return engine.render(path, RenderOptions(width=SIZE, height=SIZE, reflections="parallax", strategy="gs",
                                             fallback_light="none", probe_size=PROBE_SIZE)).image[..., :3]


def sphere_references(engine, path: str, camera: ps.Pinhole, roughness: float) -> References:
    """The references of the scene at `path`, whose probe (captured by the last render) gives level 0."""
    probes = engine.load(path).probes
    level0 = probes.probes["/World/Probe"].targets[probes.current].read_faces().astype(np.float64)
    mask = camera.sphere_pixels(CENTRE, RADIUS, SIZE, SIZE)
    rays = camera.rays(SIZE, SIZE)[mask]
    t, normals = ps.ray_sphere(camera.eye, rays, CENTRE, RADIUS)
    points = camera.eye + t[:, None] * rays
    views = -rays
    # exact: rays from each surface point along the lobe's samples to the walls
    light, weight = ggx_lobe(normals, views, roughness, np.random.default_rng(1))
    walls = ps.ray_box_exit(np.broadcast_to(points[:, None], light.shape), light, *ROOM)
    exact = np.mean(weight * ps.checker_radiance(walls, *ROOM, CELL, WALLS), axis=1)
    # split sum: along R' = box exit of P + t R - capture position
    reflected = rays - 2.0 * np.sum(rays * normals, axis=-1, keepdims=True) * normals
    projected = ps.ray_box_exit(points, reflected, *ROOM) - CENTRE
    projected /= np.linalg.norm(projected, axis=-1, keepdims=True)
    brdf = environment_brdf(np.sum(normals * views, axis=-1), roughness)
    return References(exact, brdf * reference_chain_lookup(level0, projected, roughness),
                      brdf * ggx_convolution(level0[..., :3], roughness, projected)[0], mask)


@pytest.fixture(scope="module")
def scenes(engine, tmp_path_factory):
    """Per roughness: the scene's path, its correct frame and its references."""
    folder = tmp_path_factory.mktemp("prefilter_sphere")
    out = {}
    for roughness in ROUGHNESSES:
        path, camera = sphere_scene(folder, roughness)
        frame = render_sphere(engine, path)
        out[roughness] = path, frame, sphere_references(engine, path, camera, roughness)
    return out


def scores(frame: np.ndarray, refs: References) -> dict[str, float]:
    pixels = frame[refs.mask].astype(np.float64)
    return {"frame": psnr(pixels, refs.exact), "split sum": psnr(refs.split_sum, refs.exact),
            "continuous": psnr(refs.continuous, refs.exact),
            "frame vs split sum": psnr(pixels, refs.split_sum)}


def failures(db: dict[str, float]) -> list[str]:
    """What the sphere's check rejects: the frame more than MAX_LOSS below the split sum against
    the exact answer, or below MIN_PSNR against the split sum itself."""
    out = []
    if db["frame"] < db["split sum"] - MAX_LOSS:
        out.append(f"frame {db['frame']:.1f} dB from the exact answer, split sum {db['split sum']:.1f} dB")
    if db["frame vs split sum"] < MIN_PSNR:
        out.append(f"frame {db['frame vs split sum']:.1f} dB from the split sum")
    return out


@pytest.mark.parametrize("roughness", ROUGHNESSES)
def test_rough_sphere_is_as_close_to_the_exact_answer_as_the_split_sum(scenes, roughness):
    _, frame, refs = scenes[roughness]
    db = scores(frame, refs)
    print(f"\nroughness {roughness}: against the exact answer, frame {db['frame']:.1f} dB, split sum of the reference "
          f"chain {db['split sum']:.1f} dB, at the exact roughness {db['continuous']:.1f} dB; frame against the "
          f"split sum {db['frame vs split sum']:.1f} dB")
    problems = failures(db)
    if problems:
        expected = np.zeros_like(frame)
        expected[refs.mask] = refs.split_sum
        save_failure_images(f"prefilter_sphere_{roughness}", frame, expected)
    assert not problems, f"roughness {roughness}: {problems}"


def plant(monkeypatch, engine, path: str, mistake: str) -> Prefilter | None:
    """Put `mistake` into the engine's frames of `path`; returns the planted Prefilter to release."""
    if mistake == "probe mips ignored":  # one level bound: the shader's lod r (levels - 1) is 0
        binding = ProbeGpu.binding
        monkeypatch.setattr(ProbeGpu, "binding", lambda self, index: replace(binding(self, index), levels=1))
        return None
    prefilter = planted_prefilter(engine.ctx, monkeypatch, mistake)
    monkeypatch.setattr(engine.load(path).probes, "prefilter", prefilter)
    return prefilter


@pytest.mark.parametrize("mistake", [*PREFILTER_MISTAKES, "probe mips ignored"])
def test_the_sphere_rejects_a_planted_mistake(engine, scenes, monkeypatch, mistake):
    rejected = {}
    for roughness, (path, _, refs) in scenes.items():
        prefilter = plant(monkeypatch, engine, path, mistake)
        try:
            rejected[roughness] = failures(scores(render_sphere(engine, path), refs))
        finally:
            monkeypatch.undo()
            if prefilter is not None:
                prefilter.release()
    print(f"\n{mistake}: {rejected}")
    assert any(rejected.values()), f"{mistake}: the sphere still passes at every roughness"
