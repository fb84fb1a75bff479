"""Batch rendering (renderer/batch/): time ranges, chunking, item naming and commits; the local
executor equals render_sequence chunk by chunk; a real multi-node Ray cluster on loopback addresses
gives the local executor's pixels, survives a killed actor and refuses a driver without its token."""

from __future__ import annotations

import os
import secrets
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf

import probe_scenes as ps
from renderer.batch import (
    BatchSpec,
    ChunkScheduler,
    InProcessRunner,
    ItemOutput,
    ItemStore,
    LocalExecutor,
    plan_chunks,
    probe_folders,
    run_batch,
    time_codes,
    time_label,
)
from renderer.encode import read_image
from renderer.errors import BadOption, TooLarge
from renderer.options import BakeOptions, RenderOptions

REPO = Path(__file__).resolve().parents[1]
SHOWCASE = str(REPO / "service" / "bundled_scenes" / "reflections_showcase.usda")
SHOWCASE_PROBES = ("/World/Spheres/MirrorOrbit/MirrorSphere", "/World/Spheres/BrushedMetalSphere",
                   "/World/Spheres/ReflectionAmountOrbit/ReflectionAmountSphere")
FACES = ["px", "nx", "py", "ny", "pz", "nz"]


# ---- what a batch is -----------------------------------------------------------------------------


def test_time_codes_include_the_end_and_refuse_empty_or_huge_ranges():
    assert time_codes(0, 47, 1) == [float(t) for t in range(48)]
    assert time_codes(1, 2, 0.25) == [1.0, 1.25, 1.5, 1.75, 2.0]
    assert time_codes(0, 0.3, 0.1) == pytest.approx([0.0, 0.1, 0.2, 0.3])  # 0.3/0.1 = 2.9999999999999996
    assert time_codes(5, 5, 1) == [5.0]
    with pytest.raises(BadOption, match="step must be positive"):
        time_codes(0, 10, 0)
    with pytest.raises(BadOption, match="empty"):
        time_codes(10, 0, 1)
    with pytest.raises(TooLarge, match="100001 time codes"):
        time_codes(0, 100_000, 1, max_count=100_000)
    with pytest.raises(TooLarge, match="too many"):
        time_codes(-1e308, 1e308, 1e-300)


def test_chunks_are_contiguous_near_equal_and_one_per_worker_at_least():
    assert plan_chunks(range(12), 2) == [list(range(6)), list(range(6, 12))]
    assert [len(c) for c in plan_chunks(range(10), 3)] == [4, 3, 3]
    assert plan_chunks(range(2), 4) == [[0], [1]]
    assert plan_chunks([], 2) == []
    # at most max_chunk items: k = max(workers, ceil(10 / 4)) = 3 parts
    assert plan_chunks(range(10), 1, max_chunk=4) == [[0, 1, 2, 3], [4, 5, 6], [7, 8, 9]]
    assert [len(c) for c in plan_chunks(range(48), 2, max_chunk=10)] == [10, 10, 10, 9, 9]
    # a gap (items already done) cuts a chunk: a chunk is a contiguous run of the sequence
    assert plan_chunks([0, 1, 2, 5, 6, 7], 1) == [[0, 1, 2], [5, 6, 7]]
    assert plan_chunks([0, 1, 4, 5, 6, 9], 2) == [[0, 1], [4], [5, 6], [9]]
    with pytest.raises(BadOption):
        plan_chunks(range(3), 0)


def test_items_are_named_by_index_probe_and_time():
    frames = BatchSpec("frames", SHOWCASE, (0.0, 0.5, 1.0))
    assert frames.total == 3
    assert frames.item(2).path == "frame_0002.exr" and frames.item(2).time == 1.0
    bake = BakeOptions(probe=SHOWCASE_PROBES[0], size=8).validate()
    bakes = BatchSpec("bakes", SHOWCASE, (0.0, 2.5), RenderOptions(), bake, SHOWCASE_PROBES)
    assert bakes.total == 6
    # index = time index · probes + probe index
    assert bakes.item(4).probe == SHOWCASE_PROBES[1] and bakes.item(4).time == 2.5
    assert bakes.item(4).path == "BrushedMetalSphere/t2.5"
    assert probe_folders(["/A/Probe", "/B/Probe", "/C/Other"]) == {"/A/Probe": "A_Probe", "/B/Probe": "B_Probe",
                                                                  "/C/Other": "Other"}
    assert [time_label(t) for t in (12.0, 0.5, -1.0, 1 / 3, -0.0)] == ["12", "0.5", "-1", "0.333333", "0"]
    with pytest.raises(BadOption, match="outside the batch"):
        bakes.item(6)
    with pytest.raises(BadOption, match="closer than"):
        BatchSpec("bakes", SHOWCASE, (1.0, 1.0000001), RenderOptions(), bake, SHOWCASE_PROBES[:1])
    with pytest.raises(BadOption, match="at least one time"):
        BatchSpec("frames", SHOWCASE, ())


def test_an_item_is_committed_once(tmp_path):
    spec = BatchSpec("frames", SHOWCASE, (0.0, 1.0))
    store = ItemStore(tmp_path)
    first = store.commit(spec, ItemOutput(1, {"frame_0001.exr": b"one"}, {"item_ms": 5.0}), worker="w1", attempt=1)
    assert first["index"] == 1 and first["files"] == ["frame_0001.exr"] and first["worker"] == "w1"
    assert store.commit(spec, ItemOutput(1, {"frame_0001.exr": b"one"}, {}), worker="w2", attempt=2) is None
    assert store.read(1)["worker"] == "w1"
    assert (tmp_path / "frame_0001.exr").read_bytes() == b"one"
    assert list(store.committed()) == [1]
    assert sorted(p.name for p in (tmp_path / ".items").iterdir()) == ["000001.json"], "no temporary left behind"


# ---- the local executor ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sliced_scene(tmp_path_factory):
    """A mirror sphere with a time-sliced probe (one face per frame after the first) and an
    emissive ball circling it, 60° per frame: a frame shows stale faces unless its chunk just
    started (every face captured)."""
    stage = ps.new_stage(tmp_path_factory.mktemp("batch") / "sliced.usda", 0.0, 5.0)
    ps.dome_light(stage, "/World/Sky", (0.05, 0.1, 0.2))
    ps.sphere(stage, "/World/Mirror", (0.0, 0.0, 0.0), 1.0, ps.mirror_material(stage, "/World/Looks/Mirror"))
    ball = ps.sphere(stage, "/World/Ball", (2.5, 0.0, 0.0), 0.5, ps.emissive_material(stage, "/World/Looks/Ball", (4, 2, 1)))
    move = ball.GetOrderedXformOps()[0]
    for k in range(6):
        angle = np.radians(60.0 * k)
        move.Set(Gf.Vec3d(2.5 * np.cos(angle), 0.8 * np.sin(angle), 2.5 * np.sin(angle)), float(k))
    ps.probe(stage, "/World/Probe", (0.0, 0.0, 0.0), influence=((-3, -3, -3), (3, 3, 3)), resolution=16,
             update="timeSliced", owner="/World/Mirror")
    ps.look_at_camera(stage, "/World/Camera", (0.0, 1.0, 6.0), (0.0, 0.0, 0.0))
    return ps.save(stage)


def exr_pixels(path) -> np.ndarray:
    return read_image(path)[0]


def as_half(image: np.ndarray) -> np.ndarray:
    """What a half-float EXR of the image holds."""
    return image.astype(np.float16).astype(np.float32)


@pytest.mark.gl
def test_local_executor_equals_render_sequence_per_chunk(engine, sliced_scene, tmp_path):
    options = RenderOptions(width=48, height=32, probe_size=16, strategy="gs", msaa=1)
    spec = BatchSpec("frames", sliced_scene, tuple(float(k) for k in range(6)), options)
    report = run_batch(spec, tmp_path, LocalExecutor(workers=2))
    assert not report.failed and not report.retried and len(report.committed) == 6
    records = ItemStore(tmp_path).committed()
    # chunks [0, 1, 2] and [3, 4, 5]: each first frame captures the whole probe, then one face a frame
    assert [records[k]["timings"]["captured_faces"]["/World/Probe"] for k in range(6)] == \
        [FACES, ["px"], ["nx"], FACES, ["px"], ["nx"]]
    assert len({records[0]["worker"], records[3]["worker"]}) == 2, "one chunk per worker process"
    per_chunk = [r.image for chunk in ([0.0, 1.0, 2.0], [3.0, 4.0, 5.0])
                 for r in engine.render_sequence(sliced_scene, chunk, options)]
    for k in range(6):
        assert np.array_equal(exr_pixels(tmp_path / f"frame_{k:04d}.exr"), as_half(per_chunk[k])), f"frame {k}"
    # in one uninterrupted sequence frame 3 would show faces captured at times 0-2: different pixels
    whole = [r.image for r in engine.render_sequence(sliced_scene, [float(k) for k in range(6)], options)]
    assert np.array_equal(as_half(whole[2]), as_half(per_chunk[2]))
    assert np.abs(as_half(whole[3]) - as_half(per_chunk[3])).max() > 0.1


@pytest.mark.gl
def test_a_rerun_skips_committed_items(engine, sliced_scene, tmp_path):
    options = RenderOptions(width=32, height=16, probe_size=8, strategy="gs", msaa=1)
    spec = BatchSpec("frames", sliced_scene, (0.0, 1.0, 2.0, 3.0), options)
    store = ItemStore(tmp_path)
    first = ChunkScheduler(spec, store, lambda slot: InProcessRunner(engine), 1).run([[0, 1]])
    assert sorted(first.committed) == [0, 1]
    before = (tmp_path / ".items" / "000000.json").read_text()
    todo = [k for k in range(spec.total) if store.read(k) is None]
    second = ChunkScheduler(spec, store, lambda slot: InProcessRunner(engine), 1).run(plan_chunks(todo, 1))
    assert sorted(second.committed) == [2, 3] and second.duplicates == 0
    assert (tmp_path / ".items" / "000000.json").read_text() == before
    assert second.committed[2]["timings"]["captured_faces"]["/World/Probe"] == FACES, "a resumed run starts a new chunk"


# ---- the command line ------------------------------------------------------------------------------


def batch_cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "renderer", "batch", *args], capture_output=True, text=True,
                          timeout=240, cwd=REPO, env=dict(os.environ if env is None else env, EGL_PLATFORM="surfaceless"))


@pytest.mark.gl
def test_cli_batch_writes_frames_and_bakes(tmp_path):
    frames = batch_cli(SHOWCASE, "--time", "0:2:1", "--width", "32", "--height", "18", "--probe-size", "8",
                       "--out", str(tmp_path / "frames"))
    assert frames.returncode == 0 and frames.stderr == "", frames.stderr  # no progress bar: stderr is no terminal
    for k in range(3):
        assert exr_pixels(tmp_path / "frames" / f"frame_{k:04d}.exr").shape == (18, 32, 4)
    bakes = batch_cli(SHOWCASE, "--time", "0:1:1", "--probe", *SHOWCASE_PROBES[:2], "--size", "8",
                      "--out", str(tmp_path / "bakes"))
    assert bakes.returncode == 0, bakes.stderr
    for folder in ("MirrorSphere/t0", "MirrorSphere/t1", "BrushedMetalSphere/t0", "BrushedMetalSphere/t1"):
        assert exr_pixels(tmp_path / "bakes" / folder / "px.exr").shape == (8, 8, 4)
        assert (tmp_path / "bakes" / folder / "manifest.json").is_file()


@pytest.mark.parametrize("args, words", [
    (("--time", "0:2:0"), ("step must be positive",)),
    (("--time", "2:0:1"), ("empty",)),
    (("--time", "0:2"), ("A:B:STEP",)),
    (("--time", "0:1:1", "--executor", "spark"), ("executor",)),
    (("--time", "0:1:1", "--workers", "0"), ("workers must be at least 1",)),
    (("--time", "0:1:1", "--probe", "/World/NoProbe", "--size", "8"), ("2 of 2 items failed", "/World/NoProbe")),
])
def test_cli_batch_errors_are_one_line(tmp_path, args, words):
    result = batch_cli(SHOWCASE, *args, "--out", str(tmp_path / "out"))
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for word in words:
        assert word.lower() in lines[0].lower(), lines[0]


def test_cli_batch_refuses_a_bad_ray_token_file(tmp_path):
    (tmp_path / "blank").write_text(" \n")
    for path, message in ((tmp_path / "none", "cannot read the Ray token file {}: No such file or directory"),
                          (tmp_path / "blank", "the Ray token file {} is empty"),
                          (tmp_path, "cannot read the Ray token file {}: Is a directory")):
        result = batch_cli(SHOWCASE, "--time", "0:1:1", "--executor", "ray", "--ray-token-file", str(path),
                           "--out", str(tmp_path / "out"))
        assert result.returncode == 2 and result.stderr.splitlines() == [f"error: {message.format(path)}"], result.stderr


# ---- Ray -------------------------------------------------------------------------------------------
# Three nodes on this machine (tests/ray_cluster.py): a head on 127.0.0.2 and two workers on 127.0.0.3
# and 127.0.0.4, each a raylet with 1 CPU and a 200 MB object store, token authentication on with a token
# of the cluster's own; stopped by process id after.


@pytest.fixture(scope="module")
def ray_cluster():
    pytest.importorskip("ray", reason="the ray extra is not installed (pip install -e '.[ray]')")
    from ray_cluster import LoopbackRayCluster

    cluster = LoopbackRayCluster([1, 1, 1]).start()
    try:
        yield cluster
    finally:
        cluster.stop()
    assert cluster.processes() == [], "no Ray process of the cluster is left"


@pytest.fixture(scope="module")
def ray_executor(ray_cluster):
    import ray

    from renderer.batch import RayExecutor

    with pytest.MonkeyPatch.context() as patch:  # restored after: RayExecutor sets them for this process
        for name in ("RAY_AUTH_TOKEN", "RAY_AUTH_TOKEN_PATH"):
            patch.delenv(name, raising=False)
        executor = RayExecutor(ray_cluster.address, workers=2, node_ip=ray_cluster.head_ip,
                               token_file=ray_cluster.token_file)
        assert sorted(node["NodeManagerAddress"] for node in ray.nodes() if node["Alive"]) == ray_cluster.ips
        yield executor
        ray.shutdown()


REFUSALS = {  # a driver → how Ray's reason starts
    "no token": "Token authentication is enabled on this client, but it has no token",
    "token authentication off": "RPC error: InvalidAuthToken: Authentication token is missing or incorrect",
    "another token": "RPC error: InvalidAuthToken: Authentication token is missing or incorrect",
}


@pytest.mark.ray
@pytest.mark.parametrize("driver", REFUSALS)
def test_a_driver_without_the_clusters_token_is_refused(ray_cluster, tmp_path, driver):
    """No token: Ray's client refuses before it connects. Token authentication off (no token sent) or
    another token: the head's GCS refuses."""
    env = {name: value for name, value in os.environ.items() if not name.startswith("RAY_AUTH_")}
    env["HOME"] = str(tmp_path)  # no ~/.ray/auth_token
    args = []
    if driver == "token authentication off":
        env["RAY_AUTH_MODE"] = "disabled"
    token = secrets.token_hex(32)
    if driver == "another token":
        (tmp_path / "token").write_text(token)
        args = ["--ray-token-file", str(tmp_path / "token")]
    result = batch_cli(SHOWCASE, "--time", "0:1:1", "--executor", "ray", "--address", ray_cluster.address, *args,
                       "--out", str(tmp_path / "out"), env=env)
    # Ray's C++ client may log the refusal on a line of its own first
    last = result.stderr.strip().splitlines()[-1]
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert last.startswith(f"error: cannot reach the Ray cluster at {ray_cluster.address}: {REFUSALS[driver]}"), last
    assert token not in result.stderr and not (tmp_path / "out").exists()


def local_reference(engine, spec: BatchSpec, folder: Path, workers: int) -> Path:
    """The local executor's output for the same job and chunking (its chunks one after another, on
    this process's engine)."""
    ChunkScheduler(spec, ItemStore(folder), lambda slot: InProcessRunner(engine), 1).run(plan_chunks(range(spec.total), workers))
    return folder


def assert_same_items(folder: Path, reference: Path, spec: BatchSpec) -> None:
    records, expected = ItemStore(folder).committed(), ItemStore(reference).committed()
    assert sorted(records) == list(range(spec.total))
    for index in range(spec.total):
        assert records[index]["files"] == expected[index]["files"]
        for name in records[index]["files"]:
            if name.endswith(".exr"):
                assert np.array_equal(exr_pixels(folder / name), exr_pixels(reference / name)), name


def showcase_frames() -> BatchSpec:
    return BatchSpec("frames", SHOWCASE, tuple(float(t) for t in range(12)),
                     RenderOptions(width=160, height=90, probe_size=32, strategy="gs"))


@pytest.mark.gl
@pytest.mark.ray
def test_ray_frames_job_matches_the_local_executor(engine, ray_executor, tmp_path):
    spec = showcase_frames()
    report = run_batch(spec, tmp_path / "ray", ray_executor)
    assert not report.failed and not report.retried and report.duplicates == 0
    records = ItemStore(tmp_path / "ray").committed()
    workers = {records[k]["worker"] for k in range(12)}
    assert len(workers) == 2 and all(w.startswith("ray node") for w in workers)
    assert records[0]["worker"] != records[6]["worker"], "chunks 0-5 and 6-11 on different actors"
    assert_same_items(tmp_path / "ray", local_reference(engine, spec, tmp_path / "local", 2), spec)


@pytest.mark.gl
@pytest.mark.ray
def test_ray_bakes_job_matches_the_local_executor(engine, ray_executor, tmp_path):
    bake = BakeOptions(probe=SHOWCASE_PROBES[0], size=16, strategy="gs").validate()
    spec = BatchSpec("bakes", SHOWCASE, (0.0, 12.0), bake.render, bake, SHOWCASE_PROBES)
    report = run_batch(spec, tmp_path / "ray", ray_executor)
    assert not report.failed and len(report.committed) == 6
    assert (tmp_path / "ray" / "ReflectionAmountSphere" / "t12" / "manifest.json").is_file()
    assert_same_items(tmp_path / "ray", local_reference(engine, spec, tmp_path / "local", 2), spec)


@pytest.mark.gl
@pytest.mark.ray
def test_a_killed_ray_actor_costs_only_its_unfinished_items(engine, ray_executor, tmp_path):
    spec = showcase_frames()
    killed = {}

    def kill_on_first_item(record):
        if not killed:
            runner = next(r for r in schedulers[0].runners().values() if r.name == record["worker"])
            killed.update(index=record["index"], worker=record["worker"])
            os.kill(runner.identity["pid"], signal.SIGKILL)

    schedulers = []
    report = run_batch(spec, tmp_path / "ray", ray_executor, on_item=kill_on_first_item, on_start=schedulers.append)
    assert not report.failed and report.duplicates == 0
    records = ItemStore(tmp_path / "ray").committed()
    assert sorted(records) == list(range(12)), "every item committed once"
    chunk = next(c for c in plan_chunks(range(12), 2) if killed["index"] in c)
    assert report.retried, "the actor was killed with items of its chunk left"
    assert set(report.retried) <= {k for k in chunk if k > killed["index"]}
    for index, record in records.items():
        retried = index in report.retried
        assert record["attempt"] == (2 if retried else 1), index
        assert (record["worker"] != killed["worker"]) or not retried
    # the showcase's probes update every frame, so a retried chunk renders the same pixels
    assert_same_items(tmp_path / "ray", local_reference(engine, spec, tmp_path / "local", 2), spec)
