"""The files of a bake's engine preset (SPEC §4; conventions in cubemap/presets.py): what each engine
loads with no fix-up, written beside the raw faces, with the preset's README.txt."""

from __future__ import annotations

import json
import os

from .cubemap.faces import FACE_NAMES
from .cubemap.layouts import check_faces
from .cubemap.presets import PRESET_README, three_faces, three_light_probe, to_latlong_centred_x
from .encode import opaque, write_exr, write_hdr, write_png, write_text
from .errors import BadOption
from .ktx2 import check_encoder, write_ktx2_cube
from .options import BAKE_TONEMAP, PRESETS

KTX2_PRESETS = ("three",)  # presets with a KTX2 cube: they need the KTX2 encoder (ktx2.py)


def check_preset_tools(preset: str) -> None:
    """BadOption naming what is missing when `preset`'s files cannot be written here."""
    if preset in KTX2_PRESETS:
        check_encoder(f"preset {preset}")


def write_preset(out_dir, levels, preset: str, sh9, pixel_type: str = "half", attributes: dict | None = None,
                 exposure: float = 0.0, tonemap: str = BAKE_TONEMAP) -> list[str]:
    """Write what `preset`'s engine loads with no fix-up from the bake's levels (each (6, n, n, 4);
    level 0 alone without --mips) and their SH9 (9, 3), plus README.txt; return the names (none for
    `raw`). Engine files are opaque (alpha 1).
    three: three_px.png ... (sRGB after exposure and tonemap), three_px.hdr ..., three_cube.ktx2 (every
    level), three_latlong.exr and .hdr, lightprobe.json; blender: blender_latlong.exr and .hdr."""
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
    latlong = to_latlong_centred_x(faces)
    emit(f"{preset}_latlong.exr", write_exr, latlong, attributes, pixel_type, envmap="latlong")
    emit(f"{preset}_latlong.hdr", write_hdr, latlong)
    emit("README.txt", write_text, PRESET_README[preset])
    return names
