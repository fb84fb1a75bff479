"""The files of a bake's engine preset (SPEC §4; conventions in cubemap/presets.py): what each engine
loads with no fix-up, written beside the raw faces, with the preset's README.txt."""

from __future__ import annotations

import json
import os

from .cubemap.faces import FACE_NAMES
from .cubemap.layouts import check_faces
from .cubemap.presets import (
    GLTF_MIN_MIP_SIZE,
    LATLONG_DIRECTIONS,
    PRESET_README,
    filament_level_count,
    filament_sh_metadata,
    filament_sh_text,
    gltf_irradiance_coefficients,
    preset_latlong,
    rgbd_encode,
    three_faces,
    three_light_probe,
)
from .encode import atomic_target, opaque, png_from_pixels, write_exr, write_hdr, write_png, write_text
from .errors import BadOption
from .ktx1 import write_ktx1_cube
from .ktx2 import check_encoder, write_ktx2_cube
from .options import BAKE_TONEMAP, PRESETS

KTX2_PRESETS = ("three",)  # presets with a KTX2 cube: they need the KTX2 encoder (ktx2.py)


def check_preset_tools(preset: str) -> None:
    """BadOption naming what is missing when `preset`'s files cannot be written here."""
    if preset in KTX2_PRESETS:
        check_encoder(f"preset {preset}")


def write_preset(out_dir, levels, preset: str, sh9, pixel_type: str = "half", attributes: dict | None = None,
                 exposure: float = 0.0, tonemap: str = BAKE_TONEMAP, filament_levels=None) -> list[str]:
    """Write what `preset`'s engine loads with no fix-up from the bake's levels (each (6, n, n, 4);
    level 0 alone without --mips) and their SH9 (9, 3), plus README.txt; return the names (none for
    `raw`). Engine files are opaque (alpha 1).
    three: three_px.png ... (sRGB after exposure and tonemap), three_px.hdr ..., three_cube.ktx2 (every
    level), three_latlong.exr and .hdr, lightprobe.json; blender, godot, unity, unreal: PRESET_latlong.exr
    and .hdr; gltf: gltf_ibl.gltf and gltf_specular_M_FACE.png (RGBD, levels down to GLTF_MIN_MIP_SIZE);
    filament: filament_ibl.ktx (`filament_levels`: level 0 prefiltered again at cmgen's roughness per
    level, filament_level_count of them), filament_skybox.ktx (levels[0]) and sh.txt."""
    if preset not in PRESETS:
        raise BadOption(f"preset must be one of {', '.join(PRESETS)} (got {preset!r})")
    if preset == "raw":
        return []
    check_preset_tools(preset)
    chain = [opaque(check_faces(level)) for level in levels]
    faces = chain[0]
    names: list[str] = []

    def emit(name: str, write, *args, **kwargs) -> None:
        write(os.path.join(out_dir, name), *args, **kwargs)
        names.append(name)

    if preset == "three":
        cube = three_faces(faces)
        for f, face_name in enumerate(FACE_NAMES):
            emit(f"three_{face_name}.png", write_png, cube[f], exposure, tonemap)
        for f, face_name in enumerate(FACE_NAMES):
            emit(f"three_{face_name}.hdr", write_hdr, cube[f])
        emit("three_cube.ktx2", write_ktx2_cube, [three_faces(level) for level in chain], "preset three")
        emit("lightprobe.json", write_text, json.dumps(three_light_probe(sh9), indent=2))
    if preset == "filament":
        ibl = [opaque(check_faces(level)) for level in filament_levels or ()]
        if len(ibl) != filament_level_count(faces.shape[1]):
            raise BadOption(f"the filament preset needs {filament_level_count(faces.shape[1])} prefiltered levels "
                            f"(got {len(ibl)})")
        emit("filament_ibl.ktx", write_ktx1_cube, ibl, {"sh": filament_sh_metadata(sh9)})
        emit("filament_skybox.ktx", write_ktx1_cube, [faces])
        emit("sh.txt", write_text, filament_sh_text(sh9))
    if preset == "gltf":
        images = []
        for m, level in enumerate(chain):
            if m and level.shape[1] < GLTF_MIN_MIP_SIZE:
                break
            images.append([f"gltf_specular_{m}_{face_name}.png" for face_name in FACE_NAMES])
            for f, name in enumerate(images[-1]):
                emit(name, write_bytes, png_from_pixels(rgbd_encode(level[f])))
        emit("gltf_ibl.gltf", write_text, json.dumps(gltf_ibl(images, faces.shape[1], sh9), indent=2))
    if preset in LATLONG_DIRECTIONS:
        latlong = preset_latlong(faces, preset)
        emit(f"{preset}_latlong.exr", write_exr, latlong, attributes, pixel_type, envmap="latlong")
        emit(f"{preset}_latlong.hdr", write_hdr, latlong)
    emit("README.txt", write_text, PRESET_README[preset])
    return names


def gltf_ibl(images: list[list[str]], size: int, sh9) -> dict:
    """A glTF 2.0 asset with one EXT_lights_image_based light (identity rotation, intensity 1) used by
    scene 0; images[m][f] is the file of mip m, face f."""
    return {
        "asset": {"version": "2.0", "generator": "probe-render"},
        "extensionsUsed": ["EXT_lights_image_based"],
        "images": [{"uri": name, "mimeType": "image/png"} for level in images for name in level],
        "extensions": {"EXT_lights_image_based": {"lights": [{
            "name": "probe", "rotation": [0.0, 0.0, 0.0, 1.0], "intensity": 1.0,
            "irradianceCoefficients": gltf_irradiance_coefficients(sh9), "specularImageSize": size,
            "specularImages": [[6 * m + f for f in range(6)] for m in range(len(images))]}]}},
        "scenes": [{"nodes": [], "extensions": {"EXT_lights_image_based": {"light": 0}}}],
        "scene": 0,
    }


def write_bytes(path, data: bytes) -> None:
    """A file of `data`, written atomically."""
    with atomic_target(path) as temporary:
        with open(temporary, "xb") as f:
            f.write(data)
