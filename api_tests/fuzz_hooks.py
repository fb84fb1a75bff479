"""Schemathesis hooks (SCHEMATHESIS_HOOKS=api_tests.fuzz_hooks) for the API fuzz test.

They steer generated cases towards what the small test server can serve, so that schema-valid
cases reach the renderer instead of stopping at 404 (random scene names) or 413 (frames over the
test server's limits): three in four generated scene names become a bundled scene's, and image and
probe sizes over the server's limits are folded back into range. Neither edit turns an invalid case
into a valid one (any string is a valid scene name, and sizes of 0 or below and wrong types are left
alone), so the negative cases still have to get a 4xx."""

from __future__ import annotations

import os
import zlib

import schemathesis

SCENES = ("mirror_room", "cubemap_markers", "reflections_showcase")
# The test server's limits, set by test_fuzz.py
MAX_SIDE = int(os.environ.get("FUZZ_MAX_SIDE", "64"))
MAX_PROBE_SIZE = int(os.environ.get("FUZZ_MAX_PROBE_SIZE", "16"))
LIMITS = {"width": MAX_SIDE, "height": MAX_SIDE, "probe_size": MAX_PROBE_SIZE, "size": MAX_PROBE_SIZE}


def _steer(values) -> None:
    """In place, for a body, query or path parameters: n > limit → 1 + (n − 1) mod limit for the
    sized fields; a string scene → a bundled scene, unless its checksum is a multiple of 4."""
    if not isinstance(values, dict):
        return
    for name, limit in LIMITS.items():
        value = values.get(name)
        if isinstance(value, int) and not isinstance(value, bool) and value > limit:
            values[name] = 1 + (value - 1) % limit
    scene = values.get("scene")
    if isinstance(scene, str):
        checksum = zlib.crc32(scene.encode("utf-8", "surrogatepass"))
        if checksum % 4:
            values["scene"] = SCENES[checksum % len(SCENES)]


@schemathesis.hook
def before_call(context, case, kwargs) -> None:
    for part in (case.body, case.query, case.path_parameters):
        _steer(part)
