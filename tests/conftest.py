"""Shared fixtures: one RenderEngine per session, a GL error check around every test that uses
it, and failure images (result, expected, diff) written to test-artifacts/."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("EGL_PLATFORM", "surfaceless")

REPO = Path(__file__).resolve().parents[1]
SCENES = REPO / "service" / "bundled_scenes"
ARTIFACTS = REPO / "test-artifacts"


def pytest_addoption(parser):
    parser.addoption("--update-goldens", action="store_true", help="rewrite tests/goldens from the current renderer")
    parser.addoption("--update-hashes", action="store_true", help="rewrite tests/goldens/output_hashes.json")


@pytest.fixture(scope="session")
def engine():
    from renderer.engine import RenderEngine

    engine = RenderEngine()
    yield engine
    engine.close()


@pytest.fixture(autouse=True)
def no_gl_errors(request):
    """Every GL test starts and ends with no GL error pending."""
    if "engine" not in request.fixturenames:
        yield
        return
    engine = request.getfixturevalue("engine")
    assert engine.ctx.error == "GL_NO_ERROR", "a GL error was pending before the test"
    yield
    assert engine.ctx.error == "GL_NO_ERROR", "the test left a GL error pending"


def save_failure_images(name: str, result: np.ndarray, expected: np.ndarray | None = None) -> Path:
    """Write result, expected and |difference| as EXR (linear) under test-artifacts/<name>/."""
    from renderer.encode import write_exr

    folder = ARTIFACTS / name
    folder.mkdir(parents=True, exist_ok=True)
    write_exr(folder / "result.exr", _rgba(result))
    if expected is not None:
        write_exr(folder / "expected.exr", _rgba(expected))
        write_exr(folder / "diff.exr", _rgba(np.abs(_rgba(result) - _rgba(expected))))
    return folder


def _rgba(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image, np.float32)
    if image.ndim == 2:
        image = image[..., None]
    if image.shape[-1] == 1:
        image = np.repeat(image, 3, axis=-1)
    if image.shape[-1] == 3:
        image = np.concatenate([image, np.ones(image.shape[:-1] + (1,), np.float32)], axis=-1)
    return image


def capture_draws(engine, path: str, time: float = 0.0) -> tuple[object, list]:
    """(loaded scene, a CaptureDraw per item of its frame at `time`, no probes), geometry uploaded."""
    from renderer.shading.draws import CaptureDraw

    loaded = engine.load(path)
    frame = loaded.stage.evaluate(time)
    loaded.gpu.sync(frame)
    return loaded, [CaptureDraw(item, loaded.gpu.geometries[item.geometry_key], []) for item in frame.items]
