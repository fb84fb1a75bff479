"""Faults: a client that disconnects mid-render frees its worker (a queued job is dropped, a running
one is given a worker's start time to finish and then its worker is replaced), and a full data
folder answers 507 to bakes and uploads with nothing partial ever visible, while frames go on.
(SIGTERM draining, worker crashes and deadlines are in test_server_control.py.)"""

from __future__ import annotations

import os
import subprocess
import threading
import time

import httpx
import pytest

from .support import decode, wait_until
from .test_server_control import Frozen, worker_state

pytestmark = pytest.mark.server_control

SMALL = {"scene": "mirror_room", "width": 32, "height": 18, "probe_size": 8}


def render(server, timeout: float = 120, **overrides) -> httpx.Response:
    return httpx.post(server.url + "/v1/render", json={**SMALL, **overrides}, timeout=timeout)


def abandon(server, body: dict, after_s: float = 0.3) -> None:
    """Send a render and hang up after `after_s` seconds, before its answer."""
    with pytest.raises(httpx.ReadTimeout):
        httpx.post(server.url + "/v1/render", json=body, timeout=httpx.Timeout(after_s, connect=5))


@pytest.fixture(scope="module")
def server(start_server):
    # a long deadline: only the disconnect may free the worker early
    return start_server(deadline_s=120, queue_size=4)


def test_a_render_abandoned_in_a_stuck_worker_frees_it(server):
    assert render(server).status_code == 200
    state = worker_state(server)
    with Frozen(state["pid"]):  # the render cannot finish while the worker is stopped
        abandon(server, SMALL)
        hung_up = time.monotonic()
        wait_until(lambda: worker_state(server)["pid"] != state["pid"], 30, what="the stuck worker to be replaced")
    answer = render(server)
    served_s = time.monotonic() - hung_up
    assert answer.status_code == 200 and decode(answer.content, ".png").size == (32, 18)
    assert served_s < 30, f"the next request waited {served_s:.1f} s"
    after = worker_state(server)
    assert after["deaths"] == state["deaths"] + 1 and after["state"] == "ready"


def test_a_queued_render_abandoned_is_never_run(server):
    with Frozen(worker_state(server)["pid"]):
        running = {}
        thread = threading.Thread(target=lambda: running.setdefault("answer", render(server)), daemon=True)
        thread.start()
        wait_until(lambda: worker_state(server)["state"] == "busy", 10, what="the worker to take the first job")
        abandon(server, {**SMALL, "time": 1.0})
        # the worker is stopped with the first job: an empty queue means the second was dropped unrun
        wait_until(lambda: httpx.get(server.url + "/v1/stats", timeout=10).json()["queue"]["depth"] == 0, 10,
                   what="the abandoned job to leave the queue")
    thread.join(60)
    assert running["answer"].status_code == 200


def test_a_short_render_abandoned_finishes_in_its_worker(server):
    state = worker_state(server)
    with Frozen(state["pid"]):  # the worker holds the job when the client hangs up, and resumes right after
        abandon(server, {**SMALL, "time": 2.0}, after_s=0.5)
        assert worker_state(server)["state"] == "busy"
    # a worker that finished its abandoned job within the grace is kept
    wait_until(lambda: worker_state(server)["state"] == "ready", 30, what="the abandoned frame to finish")
    assert render(server).status_code == 200
    after = worker_state(server)
    assert (after["pid"], after["deaths"]) == (state["pid"], state["deaths"]), "a worker that finished in time was replaced"


# ---- a full data folder --------------------------------------------------------------------------


@pytest.fixture
def tiny_disk(tmp_path):
    mount_point = tmp_path / "tiny-disk"
    mount_point.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mount_point)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {mounted.stderr.decode().strip()}")
    yield mount_point
    subprocess.run(["umount", "-l", str(mount_point)], check=False)


def fill(folder, leave_bytes: int):
    """Write a filler file until at most `leave_bytes` are free on the folder's device."""
    filler = folder / "filler"
    descriptor = os.open(filler, os.O_WRONLY | os.O_CREAT)
    try:
        while True:
            usage = os.statvfs(folder)
            free = usage.f_bavail * usage.f_frsize
            if free <= leave_bytes:
                break
            os.write(descriptor, b"\0" * min(64 * 1024, max(4096, free - leave_bytes)))
    except OSError:
        pass
    finally:
        os.close(descriptor)
    return filler


class BakeWatcher:
    """Lists the bakes folder as fast as it can while a bake runs: everything it ever saw that is
    not a staging folder."""

    def __init__(self, folder):
        self.folder = folder
        self.seen: set[str] = set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True)

    def _watch(self):
        while not self._stop.is_set():
            try:
                self.seen |= {path.name for path in self.folder.iterdir() if not path.name.startswith(".")}
            except OSError:
                pass

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(10)


BIG_BAKE = {"scene": "cubemap_markers", "position": [0, 1, 0], "size": 128, "float32": True, "mips": True}


@pytest.mark.parametrize("leave_bytes, layout", [(0, "cross"), (400 * 1024, "faces"), (400 * 1024, "cross")],
                         ids=["full", "room-for-some-faces", "room-for-part-of-a-mipmapped-cross"])
def test_a_full_disk_refuses_bakes_and_uploads_but_frames_go_on(start_server, tiny_disk, leave_bytes, layout):
    server = start_server(data_dir=tiny_disk)
    bake = {**BIG_BAKE, "layout": layout}
    filler = fill(tiny_disk, leave_bytes)
    with BakeWatcher(tiny_disk / "bakes") as watcher:
        answer = httpx.post(server.url + "/v1/bakes", json=bake, timeout=120)
    assert answer.status_code in (503, 507) and answer.json()["error"] in ("insufficient_storage", "unavailable"), answer.text
    assert watcher.seen == set(), f"partial bakes were visible: {watcher.seen}"
    assert [path.name for path in (tiny_disk / "bakes").iterdir()] == []
    assert httpx.get(server.url + "/v1/bakes", timeout=10).json()["bakes"] == []

    upload = httpx.post(server.url + "/v1/scenes", timeout=60,
                        files={"file": ("big.usda", b"#usda 1.0\n" + b"# padding\n" * 200_000)})
    assert upload.status_code in (503, 507), upload.text
    assert [path.name for path in (tiny_disk / "uploads").iterdir()] == []

    frame = httpx.get(server.url + "/v1/scenes/mirror_room/frame.png", params={"width": 32, "height": 18, "probe_size": 8},
                      timeout=60)
    assert frame.status_code == 200 and decode(frame.content, ".png").size == (32, 18)

    filler.unlink()
    answer = httpx.post(server.url + "/v1/bakes", json={**bake, "mips": False, "size": 16}, timeout=120)
    assert answer.status_code == 201, answer.text
