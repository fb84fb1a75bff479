"""`--preset three` in three.js itself (the npm package pinned in package-lock.json, in Chromium through
SwiftShader's WebGL2): looking along ±X, ±Y, ±Z and two off-axis directions of cubemap_markers, each of
the bake's loaders (CubeTextureLoader, HDRCubeTextureLoader, EXRLoader, HDRLoader with
EquirectangularReflectionMapping, KTX2Loader) shows the marker's colour where the USD scene puts it, and the
LightProbe from lightprobe.json lights a white sphere with the raw SH9's irradiance. KTX2Loader gives a
cube with the bake's whole mip chain: every texel of every level as the GPU decodes it against the raw
EXR levels (PSNR per face, printed), and rough spheres reading their roughness's prefiltered level."""

from __future__ import annotations

import json
import mimetypes
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from renderer.cubemap.faces import FACE_AXES, FACE_NAMES
from renderer.cubemap.layouts import sample_cubemap
from renderer.cubemap.presets import THREE_CUBE_MIRROR, three_faces
from renderer.cubemap.sh import sh_irradiance
from renderer.encode import read_image

from .support import CHROMIUM, REPO_ROOT, WEBGL_CHROMIUM_FLAGS, marker_table, needs_chromium, open_stage

THREE_ROOT = REPO_ROOT / "node_modules" / "three"
FILAMENT_ROOT = REPO_ROOT / "node_modules" / "filament"
ENGINE_PAGES = Path(__file__).parent / "engines"
ORIGIN = "http://engines.test"
EXPOSURE = -2.0  # PNG faces: markers of radiance 4 land below 1, so their colours survive the clamp
LOOKS = ("px", "nx", "py", "ny", "pz", "nz", "edge_px_near_pz", "off_axis_pz")
PROBE_INTENSITY = 64.0  # the markers scene is dark: the sphere's radiance E/pi is ~0.01 otherwise
SIZE = 64  # face size: 7 mip levels, roughness m/6
ROUGH_LOOKS = ("px", "py", "nz", "off_axis_pz")
ROUGHNESSES = (1 / 3, 0.5, 2 / 3)  # levels 2, 3 and 4 of the chain
# UASTC HDR 4x4 (transcoded by three to BC6H here), per face, peak = the level's largest radiance. Level 0
# measured 68.4-92.1 dB; levels 1-5 25.0-53.2 dB, lowest at 8x8 and 4x4, where one 4x4 block holds the blur
# of two or three saturated markers and one endpoint line cannot (the RGBA16F transcode: 64.4 and 24.9 dB).
KTX2_MIN_PSNR_DB = {0: 60.0, "other": 22.0}

needs_three = pytest.mark.skipif(not (THREE_ROOT / "build").is_dir(),
                                 reason="three.js is not installed (`make venv` runs npm ci)")

PAGE = """<!doctype html><html><head><script type="importmap">
{"imports": {"three": "/three/build/three.module.js", "three/addons/": "/three/examples/jsm/"}}
</script></head><body></body></html>"""


@pytest.fixture(scope="module")
def three_bake(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("three-bake")
    scene = REPO_ROOT / "service" / "bundled_scenes" / "cubemap_markers.usda"
    subprocess.run([sys.executable, "-m", "renderer", "bake", str(scene), "--probe", "/World/MarkerProbe",
                    "--size", str(SIZE), "--mips", "--preset", "three", "--format", "png", "--exposure", str(EXPOSURE),
                    "--quiet", "--out", str(out)], check=True, cwd=REPO_ROOT)
    return out


def serve(route, bake: Path, page: str = PAGE) -> None:
    """The page, three's and Filament's files and the bake's files, from disk: no network."""
    path = route.request.url.removeprefix(ORIGIN).split("?")[0]
    roots = {"/three/": THREE_ROOT, "/filament/": FILAMENT_ROOT, "/bake/": bake, "/engines/": ENGINE_PAGES}
    if path == "/index.html":
        return route.fulfill(body=page, content_type="text/html")
    for prefix, root in roots.items():
        if path.startswith(prefix):
            file = (root / path.removeprefix(prefix)).resolve()
            if file.is_file() and file.is_relative_to(root.resolve()):
                kinds = {".js": "text/javascript", ".wasm": "application/wasm"}
                kind = kinds.get(file.suffix) or mimetypes.guess_type(file.name)[0]
                return route.fulfill(body=file.read_bytes(), content_type=kind or "application/octet-stream")
    return route.fulfill(status=404, body="not found")


@pytest.fixture(scope="module")
def three_views(three_bake, tmp_path_factory) -> dict:
    from playwright.sync_api import sync_playwright

    markers = marker_table(open_stage("cubemap_markers"))
    directions = [list(markers[name]["direction"]) for name in LOOKS]
    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")), executable_path=str(CHROMIUM), headless=True,
            args=WEBGL_CHROMIUM_FLAGS)
        try:
            context.route(f"{ORIGIN}/**", lambda route: serve(route, three_bake))
            page = context.new_page()
            errors: list[str] = []
            page.on("pageerror", lambda error: errors.append(str(error)))
            page.goto(f"{ORIGIN}/index.html")
            looks = [[list(markers[name]["direction"]), r] for name in ROUGH_LOOKS for r in ROUGHNESSES]
            views = page.evaluate("""async ([directions, intensity, axes, looks]) => {
                const { measure, measureKtx2 } = await import('/engines/three_presets.js');
                return { ...await measure(directions, intensity), ...await measureKtx2(directions, axes, looks) };
            }""", [directions, PROBE_INTENSITY, FACE_AXES.tolist(), looks])
        finally:
            context.close()
    assert not errors, errors
    return {"markers": markers, **views}


def expected_colour(markers: dict, name: str, ldr: bool) -> np.ndarray:
    colour = np.asarray(markers[name]["emissiveColor"], np.float64)
    return np.clip(colour * 2.0**EXPOSURE, 0.0, 1.0) if ldr else colour


@needs_chromium
@needs_three
@pytest.mark.parametrize("loader", ["png_faces", "hdr_faces", "exr_latlong", "hdr_latlong", "ktx2_cube"])
def test_three_shows_each_marker_where_the_usd_scene_puts_it(three_views, loader):
    assert three_views["revision"] == json.loads((THREE_ROOT / "package.json").read_text())["version"].split(".")[1]
    for name, seen in zip(LOOKS, three_views[loader]):
        expected = expected_colour(three_views["markers"], name, ldr=loader == "png_faces")
        seen = np.asarray(seen)
        # the colour exactly; its level within the blur of a marker near a face edge (a lat-long is
        # resampled twice: from the bake's cube, then by three into its own cube)
        np.testing.assert_allclose(seen / seen.max(), expected / expected.max(), atol=0.03,
                                   err_msg=f"{loader} looking at marker {name}")
        assert 0.8 * expected.max() <= seen.max() <= 1.03 * expected.max(), f"{loader} at marker {name}: {seen}"


@needs_chromium
@needs_three
def test_three_light_probe_from_json_gives_the_raw_sh9_irradiance(three_views, three_bake):
    sh9 = np.asarray(json.loads((three_bake / "manifest.json").read_text())["sh9"]["rgb"])
    markers = three_views["markers"]
    normals = np.array([markers[name]["direction"] for name in LOOKS], np.float64)
    expected = PROBE_INTENSITY * sh_irradiance(sh9, normals) / np.pi  # white Lambert: L = albedo E / pi
    np.testing.assert_allclose(three_views["light_probe"], expected, rtol=0.02, atol=0.002 * expected.max())
    assert np.argmax(three_views["light_probe"][0]) == 0, "+X is lit by the red px marker"


def raw_levels(bake: Path) -> list[np.ndarray]:
    """The bake's raw EXR faces per mip level, RGB, (6, n, n, 3) each."""
    count = len(json.loads((bake / "manifest.json").read_text())["mips"])
    return [np.stack([read_image(bake / f"{face}{f'_mip{m}' if m else ''}.exr")[0][..., :3] for face in FACE_NAMES])
            for m in range(count)]


@needs_chromium
@needs_three
def test_ktx2_loader_gives_a_cube_with_the_whole_mip_chain(three_views, three_bake):
    texture = three_views["texture"]
    assert texture["isCubeTexture"] and texture["isCompressedCubeTexture"], texture
    assert texture["size"] == SIZE and texture["levels"] == len(raw_levels(three_bake)) == 7, texture


@needs_chromium
@needs_three
def test_ktx2_cube_texels_as_decoded_match_the_raw_levels(three_views, three_bake):
    """The round trip raw EXR -> UASTC HDR KTX2 -> KTX2Loader -> GPU: each level's faces are three_faces of
    the raw level (three's flipEnvMap mirror), within KTX2_MIN_PSNR_DB."""
    for m, raw in enumerate(raw_levels(three_bake)):
        expected = three_faces(raw)
        n = expected.shape[1]
        peak = float(expected.max())
        for f, face in enumerate(FACE_NAMES):
            seen = np.asarray(three_views["texels"][m][f], np.float64).reshape(n, n, 3)
            mse = float(np.mean((seen - expected[f]) ** 2))
            psnr = 10 * np.log10(peak**2 / max(mse, 1e-20))
            print(f"KTX2 level {m} ({n}x{n}) face {face}: PSNR {psnr:.1f} dB (peak {peak:.3g})")
            assert psnr >= KTX2_MIN_PSNR_DB.get(m, KTX2_MIN_PSNR_DB["other"]), f"level {m} face {face}: {psnr:.1f} dB"


@needs_chromium
@needs_three
def test_rough_sphere_reads_the_prefiltered_level_of_its_roughness(three_views):
    """The sphere's centre pixel (R = N = d) against each decoded level sampled along three's flipEnvMap
    direction: nearest to the level roughness (levels - 1), and within the GPU's filtering of it."""
    decoded = [np.asarray(level, np.float64).reshape(6, int(np.sqrt(len(level[0]) // 3)), -1, 3)
               for level in three_views["texels"]]
    markers = three_views["markers"]
    seen = np.asarray(three_views["rough"], np.float64).reshape(len(ROUGH_LOOKS), len(ROUGHNESSES), 3)
    for i, name in enumerate(ROUGH_LOOKS):
        d = THREE_CUBE_MIRROR @ np.asarray(markers[name]["direction"], np.float64)
        per_level = np.array([sample_cubemap(level, d[None])[0] for level in decoded])
        for j, roughness in enumerate(ROUGHNESSES):
            level = round(roughness * (len(decoded) - 1))  # an integer lod for each of ROUGHNESSES
            distance = np.abs(per_level - seen[i, j]).max(axis=1)
            assert np.argmin(distance) == level, f"marker {name}, roughness {roughness:.3f}: {distance}"
            np.testing.assert_allclose(seen[i, j], per_level[level], rtol=0.03, atol=0.01 * decoded[level].max(),
                                       err_msg=f"marker {name}, roughness {roughness:.3f} (level {level})")


needs_filament = pytest.mark.skipif(not (FILAMENT_ROOT / "filament.wasm").is_file(),
                                    reason="Filament's web runtime is not installed (`make venv` runs npm ci)")
FILAMENT_PAGE = '<!doctype html><html><head><script src="/filament/filament.js"></script></head><body></body></html>'
FILAMENT_SIZE = 64  # cmgen's chain of 64 x 64 faces: 64, 32, 16
FILAMENT_INTENSITY = 0.125  # IndirectLight intensity (exposure 1): markers of radiance 4 land at 0.5


@pytest.fixture(scope="module")
def filament_views(tmp_path_factory) -> dict:
    from playwright.sync_api import sync_playwright

    out = tmp_path_factory.mktemp("filament-bake")
    scene = REPO_ROOT / "service" / "bundled_scenes" / "cubemap_markers.usda"
    subprocess.run([sys.executable, "-m", "renderer", "bake", str(scene), "--probe", "/World/MarkerProbe",
                    "--size", str(FILAMENT_SIZE), "--preset", "filament", "--quiet", "--out", str(out)],
                   check=True, cwd=REPO_ROOT)
    markers = marker_table(open_stage("cubemap_markers"))
    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")), executable_path=str(CHROMIUM), headless=True,
            args=WEBGL_CHROMIUM_FLAGS)
        try:
            context.route(f"{ORIGIN}/**", lambda route: serve(route, out, FILAMENT_PAGE))
            page = context.new_page()
            errors: list[str] = []
            page.on("pageerror", lambda error: errors.append(str(error)))
            page.goto(f"{ORIGIN}/index.html")
            views = page.evaluate("""async ([directions, intensity]) => {
                const { measure } = await import('/engines/filament_presets.js');
                return await measure(directions, intensity);
            }""", [[list(markers[name]["direction"]) for name in LOOKS], FILAMENT_INTENSITY])
        finally:
            context.close()
    assert not errors, errors
    return {"markers": markers, "bake": out, **views}


@needs_chromium
@needs_filament
def test_filament_web_runtime_loads_cmgens_chain_and_sh(filament_views):
    """createIblFromKtx1 of filament_ibl.ktx gives a reflections cube of cmgen's levels (N down to 16) and
    `shfloats` equal to sh.txt (parsed as cmgen writes it); createSkyFromKtx1 an N x N cube of one level."""
    assert filament_views["ibl"]["levels"] == 3 and filament_views["ibl"]["width"] == FILAMENT_SIZE
    assert filament_views["sky"] == {"levels": 1, "width": FILAMENT_SIZE}
    lines = (filament_views["bake"] / "sh.txt").read_text().splitlines()
    sh_txt = np.array([[float(v) for v in line[1:line.index(")")].split(",")] for line in lines])
    np.testing.assert_allclose(np.reshape(filament_views["ibl"]["sh"], (9, 3)), sh_txt, rtol=1e-6, atol=1e-12)


@needs_chromium
@needs_filament
@pytest.mark.parametrize("sky", ["skybox", "ibl_level0"])
def test_filament_shows_each_marker_where_the_usd_scene_puts_it(filament_views, sky):
    """Filament's Skybox looking along ±X, ±Y, ±Z and two off-axis directions (a face edge, a face's
    inside) shows the marker's colour x intensity: chromaticity within 8-bit steps (0.03), level 0.8-1.03x."""
    for name, seen in zip(LOOKS, filament_views[sky]):
        expected = np.asarray(filament_views["markers"][name]["emissiveColor"], np.float64) * FILAMENT_INTENSITY
        seen = np.asarray(seen)
        np.testing.assert_allclose(seen / seen.max(), expected / expected.max(), atol=0.03,
                                   err_msg=f"Filament {sky} looking at marker {name}")
        assert 0.8 * expected.max() <= seen.max() <= 1.03 * expected.max(), f"Filament {sky} at marker {name}: {seen}"
