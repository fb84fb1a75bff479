"""Engine lifetimes: an engine that rendered frames and bakes releases every GL object it made when
it closes (counted on its still-current context just before the context goes, against a bare
context's own objects), evicting scenes returns the count to where it was, and creating and
destroying engines over and over does not grow the process.

What the context itself keeps until it goes is expected, exactly: the timer queries of the query
pool (moderngl releases queries only with their context; the pool reuses them), the idle
framebuffer and its renderbuffer that leave_framebuffers keeps in ctx.extra, and, on Mesa, up to
one program (with its two shaders) per forward variant compiled with the layer extension
(instanced capture), which glDeleteProgram leaves alive until the context is destroyed. The
program still bound at close is unbound before counting (GL defers deleting a program in use)."""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from pathlib import Path

import pytest

from renderer.engine import RenderEngine
from renderer.gl.constants import CaptureTarget
from renderer.gl.context import count_live_gl_objects, create_gl_context
from renderer.options import BakeOptions, RenderOptions

pytestmark = pytest.mark.gl
SCENES = Path(__file__).resolve().parents[1] / "service" / "bundled_scenes"
CYCLES = int(os.environ.get("ENGINE_CYCLES", "20"))  # bench/soak.py runs 200
MAX_RSS_GROWTH = 50 * 1024 * 1024
MAX_POOLED_QUERIES = 16  # a frame's GPU-timed phases, each with its own query


def resident_bytes() -> int:
    """VmRSS of this process, from /proc/self/status."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise AssertionError("no VmRSS in /proc/self/status")


def exercise(engine: RenderEngine, out_dir: Path) -> None:
    """Frames with probes, shadows, a textured sky and rough mirrors, and a bake with mips."""
    options = RenderOptions(width=32, height=18, probe_size=8)
    engine.render(str(SCENES / "mirror_room.usda"), options)
    engine.render(str(SCENES / "reflections_showcase.usda"), RenderOptions(width=32, height=18, probe_size=8, bounces=2))
    engine.bake(str(SCENES / "cubemap_markers.usda"), BakeOptions(position=(0, 1, 0), size=8, mips=True), out_dir)


def unbind_program() -> None:
    egl = ctypes.CDLL(ctypes.util.find_library("EGL") or "libEGL.so.1")
    egl.eglGetProcAddress.restype = ctypes.c_void_p
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    ctypes.CFUNCTYPE(None, ctypes.c_uint)(egl.eglGetProcAddress(b"glUseProgram"))(0)


@pytest.fixture(scope="module")
def bare_context_objects() -> dict[str, int]:
    """What a context holds before any engine uses it (moderngl's own framebuffer)."""
    ctx = create_gl_context()
    try:
        return count_live_gl_objects()
    finally:
        ctx.release()


def close_counting(engine: RenderEngine) -> dict[str, int]:
    """close() the engine; the GL objects still alive just before its context is released, less
    what the context may keep (module docstring), never below 0."""
    context_release = engine.ctx.release
    idle = 1 if "idle_framebuffer" in (engine.ctx.extra or {}) else 0
    layered = sum(1 for key in engine.forward._programs if key[0] == CaptureTarget.INSTANCED)
    kept = {"Framebuffer": idle, "Renderbuffer": idle, "Program": layered, "Shader": 2 * layered}
    counted = {}

    def count_then_release():
        unbind_program()
        counted.update(count_live_gl_objects())
        context_release()

    engine.ctx.release = count_then_release
    engine.close()
    return {kind: max(0, count - kept.get(kind, 0)) for kind, count in counted.items()}


def left_over(counted: dict[str, int], bare: dict[str, int]) -> dict[str, int]:
    """Objects beyond the bare context's own, the query pool's timer queries aside."""
    return {kind: counted[kind] - bare[kind] for kind in counted if kind != "Query" and counted[kind] != bare[kind]}


def test_a_closed_engine_leaves_no_gl_object_behind(tmp_path, bare_context_objects):
    engine = RenderEngine()
    engine.warm_up()
    exercise(engine, tmp_path)
    assert engine.live_gl_objects() > 20  # programs, targets, scenes: the count sees them
    counted = close_counting(engine)
    assert left_over(counted, bare_context_objects) == {}
    assert counted["Query"] <= MAX_POOLED_QUERIES


def test_evicting_every_scene_returns_to_the_count_after_start_up(tmp_path):
    engine = RenderEngine()
    try:
        engine.warm_up()
        exercise(engine, tmp_path / "first")
        settled = engine.live_gl_objects()  # programs and targets made on first use stay; scenes go
        for path in list(engine.scenes):
            engine.evict(path)
        exercise(engine, tmp_path / "second")
        for path in list(engine.scenes):
            engine.evict(path)
        after = without_programs(count_live_gl_objects())
        exercise(engine, tmp_path / "third")
        for path in list(engine.scenes):
            engine.evict(path)
        assert without_programs(count_live_gl_objects()) == after
        assert sum(after.values()) <= settled
    finally:
        engine.close()


def without_programs(counts: dict[str, int]) -> dict[str, int]:
    """Programs and shaders are compiled per variant on first use and kept: bounded, not leaked."""
    return {kind: count for kind, count in counts.items() if kind not in ("Program", "Shader")}


def test_engines_created_and_destroyed_do_not_grow_the_process(tmp_path, bare_context_objects):
    def cycle(index: int) -> int:
        engine = RenderEngine()
        engine.warm_up()
        exercise(engine, tmp_path / f"bake-{index}")
        assert left_over(close_counting(engine), bare_context_objects) == {}, f"cycle {index}"
        return resident_bytes()

    cycle(0)  # first use loads the driver and the USD plugins
    baseline = cycle(1)
    peak = max(cycle(index) for index in range(2, CYCLES))
    assert peak - baseline < MAX_RSS_GROWTH, f"resident memory grew {(peak - baseline) / 2**20:.1f} MB over {CYCLES} engines"
