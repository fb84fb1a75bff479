"""KTX2 cube maps in UASTC HDR 4x4 with a given mip chain, through Basis Universal's encoder (npm
`ktx2-encoder`, its wasm build of Basis Universal 2.5) and `ktx-parse` (the KTX2 container), run by
Node.js (ktx2_cube.mjs beside this file).

Why these: three.js r187's KTX2Loader returns a flat 2D DataTexture for an uncompressed KTX2 and
loads cubes only in Basis formats (ETC1S, UASTC, UASTC HDR) or GPU block formats; UASTC HDR is the
one that keeps HDR radiance. KTX-Software's Python bindings (PyPI `pyktx`, an sdist) need an
installed libktx, which Debian 12 does not package. The node packages are pinned in
package-lock.json; KTX2_NODE_MODULES names their folder (default: the checkout's node_modules). It is
not a PROBE_ variable: those are the service's settings, which refuse names they do not know.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from .cubemap.faces import FACE_NAMES
from .cubemap.layouts import check_faces
from .encode import atomic_target, write_exr
from .errors import BadOption

SCRIPT = Path(__file__).with_name("ktx2_cube.mjs")
NODE_PACKAGES = ("ktx2-encoder", "ktx-parse")
# Encoding time: measured 10.6 s, 18.7 s, 39.5 s for the whole chains of 128, 256, 512 faces (about 19 us
# per texel on this 2-core machine, busy); the encoder is stopped after 5 times that (and 60 s).
ENCODE_TIMEOUT_S_PER_TEXEL = 1e-4
ENCODE_TIMEOUT_S_MIN = 60.0


def node_modules() -> Path:
    return Path(os.environ.get("KTX2_NODE_MODULES", Path(__file__).resolve().parents[1] / "node_modules"))


def missing_encoder() -> str | None:
    """What the KTX2 encoder lacks here, in one line, or None when Node.js and the packages are there."""
    if shutil.which("node") is None:
        return "Node.js (`node`) is not on PATH"
    absent = [name for name in NODE_PACKAGES if not (node_modules() / name / "package.json").is_file()]
    if absent:
        return f"npm package(s) {', '.join(absent)} not in {node_modules()} (npm ci; or set KTX2_NODE_MODULES)"
    return None


def check_encoder(purpose: str) -> None:
    """BadOption naming what is missing when the KTX2 encoder cannot run."""
    missing = missing_encoder()
    if missing:
        raise BadOption(f"{purpose} needs the KTX2 encoder: {missing}")


def write_ktx2_cube(path, levels, purpose: str = "a KTX2 cube") -> None:
    """A KTX2 cube file of `levels` (each (6, n_m, n_m, C) linear radiance, GL faces px nx py ny pz nz,
    row 0 = a face's first row, n_m halving per level), UASTC HDR 4x4: RGB only, alpha dropped."""
    check_encoder(purpose)
    chain = [check_faces(level) for level in levels]
    for m, level in enumerate(chain[1:], 1):
        if level.shape[1] != max(1, chain[0].shape[1] >> m):
            raise BadOption(f"KTX2 level {m} is {level.shape[1]} texels wide, not {max(1, chain[0].shape[1] >> m)}")
    with tempfile.TemporaryDirectory(prefix="ktx2-") as work, atomic_target(str(path)) as temporary:
        face_files = []
        for m, level in enumerate(chain):
            for f, name in enumerate(FACE_NAMES):
                face_files.append(os.path.join(work, f"{m}_{name}.exr"))
                rgb = np.concatenate([level[f, ..., :3], np.ones_like(level[f, ..., :1])], axis=-1)
                write_exr(face_files[-1], rgb, None, "float", compression="none")
        texels = sum(level.shape[0] * level.shape[1] * level.shape[2] for level in chain)
        timeout = ENCODE_TIMEOUT_S_MIN + ENCODE_TIMEOUT_S_PER_TEXEL * texels
        done = subprocess.run(["node", str(SCRIPT), str(node_modules()), temporary, *face_files],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, timeout=timeout)
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["no message"])[-1]
            raise RuntimeError(f"the KTX2 encoder failed ({done.returncode}): {last}")
