"""Soak: mixed requests (frames, bakes, uploads, scene listings, stats) against one server keep the
worker's resident memory, both processes' open descriptors and the worker's live GL objects flat
after warm-up; the scene cache stays within its byte budget over 50 distinct uploads, evicting the
least recently used, and an evicted scene renders again the same. SOAK_REQUESTS sets the count
(200 here, 2000 in `make soak`)."""

from __future__ import annotations

import os
from pathlib import Path

import httpx
import numpy as np
import pytest

from .support import decode

pytestmark = pytest.mark.server_control

REQUESTS = int(os.environ.get("SOAK_REQUESTS", "200"))
WARM_UP_FRACTION = 0.25
MAX_GROWTH = 0.10
FRAME = {"width": 32, "height": 18, "probe_size": 8}


def proc_status(pid: int, field: str) -> int:
    """A kB field of /proc/<pid>/status, in bytes."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) * 1024
    raise AssertionError(f"no {field} for process {pid}")


def open_descriptors(pid: int) -> int:
    return len(os.listdir(f"/proc/{pid}/fd"))


def worker(server) -> dict:
    [entry] = httpx.get(server.url + "/v1/stats", timeout=10).json()["workers"]
    return entry


def small_scene(index: int) -> bytes:
    """A distinct upload: a mirror sphere (an automatic probe) over a floor of `index` + 2 squares a side."""
    side = index + 2
    points = ", ".join(f"({x}, 0, {z})" for z in range(side + 1) for x in range(side + 1))
    quads = ", ".join(f"{z * (side + 1) + x}, {z * (side + 1) + x + 1}, {(z + 1) * (side + 1) + x + 1}, {(z + 1) * (side + 1) + x}"
                      for z in range(side) for x in range(side))
    return f"""#usda 1.0
(
    upAxis = "Y"
)
def Xform "World"
{{
    def Mesh "Floor"
    {{
        int[] faceVertexCounts = [{", ".join(["4"] * side * side)}]
        int[] faceVertexIndices = [{quads}]
        point3f[] points = [{points}]
    }}
    def Sphere "Mirror" (prepend apiSchemas = ["MaterialBindingAPI"])
    {{
        double radius = 0.5
        double3 xformOp:translate = ({side / 2}, 1, {side / 2})
        uniform token[] xformOpOrder = ["xformOp:translate"]
        rel material:binding = </World/Chrome>
    }}
    def Material "Chrome"
    {{
        token outputs:surface.connect = </World/Chrome/Surface.outputs:surface>
        def Shader "Surface"
        {{
            uniform token info:id = "UsdPreviewSurface"
            float inputs:metallic = 1
            float inputs:roughness = 0
            token outputs:surface
        }}
    }}
}}
""".encode()


def mixed_request(server, index: int) -> int:
    """One request of the mix, by index: frames (POST and GET, three scenes, moving time), a bake
    then its deletion, an upload of a scene seen before, the scene list, stats."""
    kind = index % 8
    url = server.url
    if kind in (0, 1, 2):
        scene = ("mirror_room", "reflections_showcase", "cubemap_markers")[kind]
        answer = httpx.post(url + "/v1/render", json={"scene": scene, "time": index % 24, **FRAME}, timeout=120)
    elif kind == 3:
        answer = httpx.get(f"{url}/v1/scenes/mirror_room/frame.exr", params={"time": index % 48, **FRAME}, timeout=120)
    elif kind == 4:
        answer = httpx.post(url + "/v1/bakes", json={"scene": "cubemap_markers", "position": [0, 1, 0], "size": 8,
                                                     "mips": index % 16 == 4}, timeout=120)
        if answer.status_code == 201:
            assert httpx.delete(url + answer.json()["urls"]["manifest"].rsplit("/", 1)[0], timeout=10).status_code == 204
    elif kind == 5:
        answer = httpx.post(url + "/v1/scenes", files={"file": ("s.usda", small_scene(index % 3))}, timeout=120)
    elif kind == 6:
        answer = httpx.get(url + "/v1/scenes", timeout=120)
    else:
        answer = httpx.get(url + "/v1/stats", timeout=10)
    return answer.status_code


def snapshot(server) -> dict:
    state = worker(server)
    return {"worker_rss": proc_status(state["pid"], "VmRSS"), "worker_fds": open_descriptors(state["pid"]),
            "server_fds": open_descriptors(server.process.pid), "gl_objects": state["gl_objects"],
            "server_rss": proc_status(server.process.pid, "VmRSS")}


def test_mixed_requests_keep_memory_descriptors_and_gl_objects_flat(start_server):
    server = start_server(max_width=64, max_height=64, max_probe_size=16)
    pid = worker(server)["pid"]
    warm_up = max(16, int(REQUESTS * WARM_UP_FRACTION))
    statuses = [mixed_request(server, index) for index in range(warm_up)]
    before = snapshot(server)
    statuses += [mixed_request(server, index) for index in range(warm_up, REQUESTS)]
    after = snapshot(server)
    assert set(statuses) <= {200, 201}, sorted(set(statuses))
    assert worker(server)["pid"] == pid and worker(server)["deaths"] == 0
    growth = {name: (after[name] - before[name]) / before[name] for name in before}
    print(f"soak of {REQUESTS} requests: before {before}, after {after}, growth "
          + ", ".join(f"{name} {value:+.1%}" for name, value in growth.items()))
    for name, value in growth.items():
        assert value < MAX_GROWTH, f"{name} grew {value:.1%} after warm-up: {before[name]} → {after[name]}"


def test_the_scene_cache_keeps_to_its_budget_and_reloads_evicted_scenes(start_server):
    budget = 1024 * 1024
    server = start_server(max_width=64, max_height=64, max_probe_size=16, scene_cache_bytes=budget)
    first = None
    ids = []
    for index in range(50):
        upload = httpx.post(server.url + "/v1/scenes", files={"file": (f"s{index}.usda", small_scene(index))}, timeout=120)
        assert upload.status_code == 201, upload.text
        ids.append(upload.json()["id"])
        frame = httpx.post(server.url + "/v1/render", json={"scene": ids[-1], "format": "exr", **FRAME}, timeout=120)
        assert frame.status_code == 200, frame.text
        if first is None:
            first = decode(frame.content, ".exr").pixels
        state = worker(server)
        assert state["scene_cache_bytes"] <= budget or state["scenes_cached"] == 1, state
    assert worker(server)["scenes_cached"] < 50
    again = httpx.post(server.url + "/v1/render", json={"scene": ids[0], "format": "exr", **FRAME}, timeout=120)
    assert again.status_code == 200
    assert np.array_equal(decode(again.content, ".exr").pixels, first), "the reloaded scene renders differently"
    assert worker(server)["scene_cache_bytes"] <= budget
