"""The scene cache (renderer/scene/cache.py): a later load of the same scene takes its static
geometry, clusters and decoded textures from disk and renders the same pixels; an edited layer
misses; a corrupt entry is logged, ignored and rebuilt; the folder keeps within its bound, least
recently used entries out first; concurrent writers of one entry leave a whole entry."""

from __future__ import annotations

import logging
import os
import shutil
import threading
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from conftest import SCENES, save_failure_images
from renderer.options import RenderOptions
from renderer.scene.cache import ENTRY_SUFFIX, SceneCache, pack, unpack
from usd_builders import camera, distant_light, new_stage, quad

OPTIONS = RenderOptions(width=96, height=54, reflections="none", time=6.0)


@contextmanager
def cached(engine, folder: Path, max_bytes: int = 1 << 30):
    """The engine loading through a cache in `folder` for the block (its loaded scenes forgotten)."""
    for path in list(engine.scenes):
        engine.evict(path)
    engine.cache = SceneCache(folder, max_bytes)
    try:
        yield engine.cache
    finally:
        for path in list(engine.scenes):
            engine.evict(path)
        engine.cache = None


def entries(folder: Path) -> list[Path]:
    return sorted(folder.glob(f"*{ENTRY_SUFFIX}"))


def assert_same_image(result: np.ndarray, expected: np.ndarray, name: str) -> None:
    if not np.array_equal(result, expected):
        save_failure_images(name, result, expected)
        pytest.fail(f"{name}: {int(np.count_nonzero(np.any(result != expected, axis=-1)))} pixels differ")


@pytest.mark.parametrize("scene", ["stress", "reflections_showcase"])  # meshes; a textured material
def test_second_load_hits_and_renders_bit_equal(engine, tmp_path, scene):
    path = str(SCENES / f"{scene}.usda")
    plain = engine.render(path, OPTIONS).image
    with cached(engine, tmp_path) as cache:
        first = engine.render(path, OPTIONS).image
        assert cache.misses > 0 and entries(tmp_path)
        misses, hits = cache.misses, cache.hits
        engine.evict(path)  # as a new process would: nothing of the scene in memory
        second = engine.render(path, OPTIONS)
        assert cache.misses == misses, "the second load built something again"
        assert cache.hits > hits
    assert_same_image(first, plain, f"cache_{scene}_first")
    assert_same_image(second.image, plain, f"cache_{scene}_second")
    assert second.stats["warnings"] == len(engine.load(path).stage.warnings)  # warnings replayed, not lost


def square_scene(path: Path, half_size: float) -> None:
    stage = new_stage(path)
    quad(stage, "/World/Square", (0.0, 0.0, 0.0), half_size)
    camera(stage, "/World/Camera", (0.0, 0.0, 5.0))
    distant_light(stage, "/World/Sun", (0.0, 0.0, 0.0))
    stage.GetRootLayer().Save()


def test_an_edited_layer_misses(engine, tmp_path):
    scene = tmp_path / "square.usda"
    square_scene(scene, 0.5)
    options = RenderOptions(width=64, height=36, reflections="none")
    with cached(engine, tmp_path / "cache") as cache:
        small = engine.render(str(scene), options).image
        misses = cache.misses
        (tmp_path / "edit").mkdir()
        square_scene(tmp_path / "edit" / "square.usda", 1.0)  # the same prims, bigger
        shutil.copyfile(tmp_path / "edit" / "square.usda", scene)
        os.utime(scene, ns=(os.stat(scene).st_mtime_ns + 10**9,) * 2)  # a new mtime: the engine reloads it
        big = engine.render(str(scene), options).image
        assert cache.misses > misses, "the edited layer was served from the old entry"
        frame = engine.load(str(scene)).stage.evaluate(None)
        assert np.abs(frame.geometries["/World/Square"].positions).max() == pytest.approx(1.0)
    changed = np.count_nonzero(np.any(np.abs(big - small) > 0.01, axis=-1))
    assert changed > 0.05 * small.shape[0] * small.shape[1], changed  # the bigger square covers more


def test_a_corrupt_entry_is_ignored_with_a_warning_and_rebuilt(engine, tmp_path, caplog):
    path = str(SCENES / "stress.usda")
    plain = engine.render(path, OPTIONS).image
    with cached(engine, tmp_path) as cache:
        engine.render(path, OPTIONS)
        written = entries(tmp_path)
        for k, entry in enumerate(written):  # every entry damaged: truncated, or a byte flipped
            data = bytearray(entry.read_bytes())
            if k % 2:
                data = data[: len(data) // 2]
            else:
                data[-1] ^= 0xFF
            entry.write_bytes(bytes(data))
        engine.evict(path)
        with caplog.at_level(logging.WARNING, logger="renderer.scene.cache"):
            again = engine.render(path, OPTIONS).image
        assert sum("corrupt" in record.getMessage() for record in caplog.records) == len(written)
        for entry in entries(tmp_path):  # rebuilt: every entry reads back
            unpack(entry.read_bytes())
        assert cache.misses >= len(written)
    assert_same_image(again, plain, "cache_corrupt_rebuilt")


def test_the_size_bound_evicts_the_least_recently_used(tmp_path):
    cache = SceneCache(tmp_path, max_bytes=3000)
    block = {"data": np.zeros(1000, np.uint8)}  # ~1.1 kB an entry with its index
    for k, key in enumerate(("a", "b")):
        cache.put(key, block)
        os.utime(tmp_path / f"{key}{ENTRY_SUFFIX}", ns=(10**18 + k,) * 2)  # written in this order
    assert cache.get("a") is not None  # a is now the most recently used
    cache.put("c", block)  # three entries are over the bound: b goes
    assert {p.name for p in entries(tmp_path)} == {f"a{ENTRY_SUFFIX}", f"c{ENTRY_SUFFIX}"}
    assert cache.nbytes <= 3000
    assert cache.get("b") is None


def test_concurrent_writers_of_one_entry_leave_it_whole(tmp_path):
    arrays = {"positions": np.arange(300000, dtype=np.float32).reshape(-1, 3)}
    caches = [SceneCache(tmp_path) for _ in range(6)]
    seen: list[bool] = []

    def write_and_read(cache: SceneCache) -> None:
        for _ in range(5):
            cache.put("shared", arrays)
            got = cache.get("shared")
            seen.append(got is not None and np.array_equal(got["positions"], arrays["positions"]))

    threads = [threading.Thread(target=write_and_read, args=(cache,)) for cache in caches]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert all(seen) and len(seen) == 30
    assert [p.name for p in tmp_path.iterdir()] == [f"shared{ENTRY_SUFFIX}"]  # no temporary file left


def test_entries_hold_arrays_not_pickles():
    with pytest.raises(TypeError):
        pack({"objects": np.array([object()], dtype=object)})
    with pytest.raises(ValueError):
        unpack(b"PK\x03\x04 a zip, not an entry")


def test_the_cli_keeps_its_cache_where_told(tmp_path):
    """--cache-dir (or PROBE_RENDER_CACHE) gives the CLI's engine its cache folder."""
    import subprocess
    import sys

    out = tmp_path / "frame.exr"
    folder = tmp_path / "cli-cache"
    env = {**os.environ, "PROBE_RENDER_CACHE": str(folder)}
    command = [sys.executable, "-m", "renderer", "render", str(SCENES / "mirror_room.usda"), "--width", "32",
               "--height", "18", "--reflections", "none", "--out", str(out), "--quiet"]
    subprocess.run(command, check=True, env=env, cwd=Path(__file__).resolve().parents[1], timeout=120)
    assert entries(folder)
    shutil.rmtree(folder)
    other = tmp_path / "flag-cache"
    subprocess.run(command + ["--cache-dir", str(other)], check=True, env=env,
                   cwd=Path(__file__).resolve().parents[1], timeout=120)
    assert entries(other) and not folder.exists()


def test_a_scene_with_a_materialx_document_loads_warm(engine, tmp_path):
    """A layer that references a .mtlx is rewritten in memory (materialx.py): its text, not the file
    on disk, goes into the key, and the second load hits and draws the same pixels."""
    from test_materialx_render import CASES, LIT, write_scene

    path = write_scene(tmp_path, "materialx", "mtlx", sorted(CASES)[0])
    plain = engine.render(path, LIT).image
    with cached(engine, tmp_path / "cache") as cache:
        first = engine.render(path, LIT).image
        misses = cache.misses
        engine.evict(path)
        second = engine.render(path, LIT).image
        assert cache.misses == misses and cache.hits > 0
    assert_same_image(first, plain, "cache_materialx_first")
    assert_same_image(second, plain, "cache_materialx_second")
