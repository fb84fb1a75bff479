"""The bake manifest (`manifest.json`, SPEC §4) and the provenance that EXR headers repeat.
Plain functions of plain values: the engine, the CLI and the service all call these."""

from __future__ import annotations

import json
import math
import os
import uuid
from importlib import metadata

import numpy as np
import OpenImageIO as oiio

from .cubemap.faces import FACE_NAMES
from .cubemap.presets import PRESET_CONVENTIONS
from .encode import write_text
from .errors import BadOption
from .options import LAYOUTS, PRESETS

SCHEMA_VERSION = 1
CONVENTIONS = {"faces": "gl-cubemap", "cube": "openexr-cube", "latlong": "openexr-latlong", "cross": "hcross"}
Z_UP_ROTATION = "(x, y, z) -> (x, z, -y)"
SH9_ORDER = ("l=0..2, m=-l..l, real, no Condon-Shortley phase: 1, y, z, x, xy, yz, 3z^2-1, xz, x^2-y^2 "
             "(THREE.SphericalHarmonics3's order and basis)")


def _package_version(distribution: str) -> str:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return "unknown"


def provenance(gl_renderer: str) -> dict:
    """What made a file: renderer, usd-core and OpenImageIO versions and the GL_RENDERER string."""
    return {
        "renderer": _package_version("probe-render"),
        "usd_core": _package_version("usd-core"),
        "openimageio": oiio.__version__,
        "gl_renderer": gl_renderer,
    }


def provenance_attributes(prov: dict) -> dict:
    """The provenance as EXR header attributes: provenance:<key> -> string."""
    return {f"provenance:{key}": str(value) for key, value in prov.items()}


def mip_levels(face_size: int, count: int) -> list[dict]:
    """Level m of a chain of M levels: face size max(1, N >> m), perceptual roughness m/(M - 1)
    (0 for a single level)."""
    return [
        {"level": m, "size": max(1, face_size >> m), "roughness": m / (count - 1) if count > 1 else 0.0}
        for m in range(count)
    ]


def _vector(name: str, value, length: int = 3) -> list[float]:
    v = np.asarray(value, np.float64).reshape(-1)
    if v.size != length or not np.all(np.isfinite(v)):
        raise BadOption(f"manifest {name} must be {length} finite numbers (got {value!r})")
    return [float(x) for x in v]


def _box(name: str, box) -> dict | None:
    """(min, max) -> {"min": [..], "max": [..]}; None stays None (an unbounded probe)."""
    if box is None:
        return None
    low, high = box
    return {"min": _vector(f"{name} min", low), "max": _vector(f"{name} max", high)}


def build_manifest(
    *,
    scene: str,
    time_code: float,
    probe_path: str | None,
    position,
    face_size: int,
    layout: str,
    pixel_type: str,
    sh9,
    files: list[str],
    proxy_box=None,
    influence_box=None,
    box_transform=None,
    stage_up_axis: str = "Y",
    mip_count: int = 1,
    phases_ms: dict | None = None,
    parts_ms: dict | None = None,
    options: dict | None = None,
    provenance_info: dict | None = None,
    bake_id: str | None = None,
    preset: str = "raw",
) -> dict:
    """Every field SPEC §4 lists for manifest.json, as a JSON-ready dict.

    position and boxes are in stage coordinates and units. box_transform maps the boxes'
    probe-local space to the stage (an oriented box when rotated): 16 numbers, the column-vector
    matrix M (p_stage = M p_local) in column-major order, which is USD's GfMatrix4d element
    order (translation in elements 12..14). sh9 is the (9, 3) SH9 of the sky-composited
    radiance in the Y-up frame of the cubemap. preset names the engine files beside the raw ones
    and their conventions (cubemap/presets.py).
    """
    if layout not in LAYOUTS:
        raise BadOption(f"layout must be one of {', '.join(LAYOUTS)} (got {layout!r})")
    if preset not in PRESETS:
        raise BadOption(f"preset must be one of {', '.join(PRESETS)} (got {preset!r})")
    if stage_up_axis not in ("Y", "Z"):
        raise BadOption(f"up axis must be Y or Z (got {stage_up_axis!r})")
    if not math.isfinite(time_code):
        raise BadOption(f"time code must be finite (got {time_code})")
    coefficients = np.asarray(sh9, np.float64)
    if coefficients.shape != (9, 3):
        raise BadOption(f"SH9 coefficients must be 9 x 3 (got shape {coefficients.shape})")
    return {
        "schema_version": SCHEMA_VERSION,
        "id": bake_id or uuid.uuid4().hex,
        "scene": scene,
        "time_code": float(time_code),
        "probe": probe_path,
        "position": _vector("position", position),
        "proxy_box": _box("proxy box", proxy_box),
        "influence_box": _box("influence box", influence_box),
        "box_transform": None if box_transform is None else _vector("box transform", box_transform, 16),
        "face_size": int(face_size),
        "layout": layout,
        "face_order": list(FACE_NAMES),
        "conventions": dict(CONVENTIONS),
        "preset": {"name": preset, "conventions": dict(PRESET_CONVENTIONS[preset])},
        "up_axis": {
            "stage": stage_up_axis,
            "cubemap_frame": "Y-up",
            "rotation": Z_UP_ROTATION if stage_up_axis == "Z" else "none",
        },
        "pixel_type": pixel_type,
        "mips": mip_levels(int(face_size), mip_count),
        "sh9": {"order": SH9_ORDER, "rgb": coefficients.tolist()},
        "phases_ms": dict(phases_ms or {}),
        "parts_ms": dict(parts_ms or {}),  # the parts of a split phase (`capture.probe_faces`, …), as frames' stats
        "options": dict(options or {}),
        "provenance": dict(provenance_info or {}),
        "files": list(files),
    }


def write_manifest(out_dir, manifest: dict) -> str:
    """Write manifest.json atomically into out_dir; return its file name."""
    name = "manifest.json"
    write_text(os.path.join(out_dir, name), json.dumps(manifest, indent=2))
    return name
