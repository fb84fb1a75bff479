"""Every entry that ../shared/usd-corpus/README.md lists (real public USD assets, usdview's
screenshots beside them) renders: not black, not one flat colour, wherever it draws anything."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from renderer.errors import InvalidScene
from renderer.options import RenderOptions
from renderer.scene import open_scene

CORPUS = Path(__file__).resolve().parents[1].parent / "shared" / "usd-corpus"
SCENE_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")
# entries usd-core itself refuses to open (the asset tests a value USD rejects): the field USD names
UNREADABLE_BY_USD = {
    "test_assets/foundation/stage_configuration/framesPerSecond/framesPerSecond_-1.usda": "framesPerSecond",
    "test_assets/foundation/stage_configuration/framesPerSecond/framesPerSecond_0.usda": "framesPerSecond",
}

# entries known to author what the renderer skips or approximates: warning features their info must list
KNOWN_WARNINGS = {
    "full_assets/SubdivisionSurfaces/Creases_SpinningPyramids.usda": {"subdivision"},  # creases drawn smooth
    "full_assets/Teapot/DrawModes.usd": {"draw-mode", "shader-input"},
    "test_assets/AlphaBlendModeTest/AlphaBlendModeTest.usd": {"asset"},  # its normal maps' files are not in the corpus
}


def corpus_entries() -> list[str]:
    """The entry files of the README's table, relative to CORPUS: a path ending in `…` stands for
    every scene file under that folder (layers named `_*` are parts of others), `.usdz` after a
    path for the same path as usdz, and a relative name for a file beside (or above) the row's first."""
    entries = []
    for line in (CORPUS / "README.md").read_text().splitlines():
        if not line.startswith("| `"):
            continue
        first = None
        for name in re.findall(r"`([^`]+)`", line.split("|")[1]):
            if name.startswith("."):
                entries.append(str(Path(entries[-1]).with_suffix(name)))
            elif name.endswith("…"):
                folder = CORPUS / name.rstrip("…/")
                entries += [str(p.relative_to(CORPUS)) for p in sorted(folder.rglob("*"))
                            if p.suffix in SCENE_SUFFIXES and not p.name.startswith("_")]
            elif first is None:
                first = Path(name)
                entries.append(name)
            else:
                beside = next(folder / name for folder in first.parents if (CORPUS / folder / name).exists())
                entries.append(str(beside))
    return entries


pytestmark = [pytest.mark.gl,
              pytest.mark.skipif(not CORPUS.is_dir(), reason=f"no USD corpus at {CORPUS}")]


@pytest.mark.parametrize("entry", corpus_entries() if CORPUS.is_dir() else [])
def test_corpus_entry_is_neither_black_nor_flat(engine, entry):
    scene = str(CORPUS / entry)
    if entry in UNREADABLE_BY_USD:
        with pytest.raises(InvalidScene, match=UNREADABLE_BY_USD[entry]):
            engine.render(scene, RenderOptions(width=160, height=90))
        return
    result = engine.render(scene, RenderOptions(width=160, height=90, reflections="none", msaa=1))
    features = {warning["feature"] for warning in engine.info(scene)["warnings"]}
    engine.evict(scene)
    assert KNOWN_WARNINGS.get(entry, set()) <= features, f"{entry} warns of {sorted(features)}"
    rgb = result.image[..., :3]
    assert rgb.max() > 0.0, f"{entry} is black"
    if result.stats["triangles"]:
        assert np.ptp(rgb) > 1e-3, f"{entry} is one flat colour {rgb[0, 0]}"


def test_known_warnings_name_corpus_entries():
    assert set(KNOWN_WARNINGS) <= set(corpus_entries())


# entries that move: an xform animation and a UsdSkel skinned mesh (startTimeCode, a later time)
MOVING = {
    "test_assets/USDZ/AnimatedCube/AnimatedCube.usdz": (None, 20.0),
    "test_assets/USDZ/RiggedSimple/RiggedSimple.usdz": (None, 25.0),
}


@pytest.mark.parametrize("entry", sorted(MOVING))
def test_moving_entries_change_between_two_times(engine, entry):
    scene = str(CORPUS / entry)
    images = [engine.render(scene, RenderOptions(width=160, height=90, reflections="none", msaa=1, time=time)).image
              for time in MOVING[entry]]
    engine.evict(scene)
    assert np.abs(images[0] - images[1]).max() > 0.05, f"{entry} does not move"


TEXTURE_COORDINATES = "test_assets/TextureCoordinateTest/TextureCoordinateTest"


@pytest.mark.skipif(not CORPUS.is_dir(), reason=f"no USD corpus at {CORPUS}")
def test_the_materialx_texture_coordinate_test_reads_its_document(engine):
    """TextureCoordinateTestMaterialX.usda references its .mtlx (standard_surface, an image in a
    nodegraph): it composes without a warning, each card reads the template as the UsdPreviewSurface
    variant does (same file, st, wrap; the document multiplies by nothing, so the cards are white
    with the template's black marks where the other variant tints them), and its frame shows them."""
    path = str(CORPUS / f"{TEXTURE_COORDINATES}MaterialX.usda")
    scene = open_scene(path)
    assert scene.info()["warnings"] == []
    preview_items = open_scene(str(CORPUS / f"{TEXTURE_COORDINATES}.usda")).evaluate().items
    preview = {item.path.rsplit("/", 3)[-3]: item.material for item in preview_items}
    for item in scene.evaluate().items:
        card = item.path.rsplit("/", 3)[-3]
        if card == "BackPlane":
            assert item.material.diffuse == pytest.approx(preview[card].diffuse) and not item.material.textures
            continue
        texture, reference = item.material.textures["diffuseColor"], preview[card].textures["diffuseColor"]
        assert (texture.file, texture.wrap_s, texture.wrap_t, texture.st_transform) == (
            reference.file, reference.wrap_s, reference.wrap_t, reference.st_transform), card
        assert texture.scale == (1.0, 1.0, 1.0, 1.0) and item.material.roughness == preview[card].roughness == 1.0
    rgb = engine.render(path, RenderOptions(width=160, height=90, reflections="none", msaa=1)).image[..., :3]
    engine.evict(path)
    white = (rgb.min(axis=-1) > 0.5) & (np.ptp(rgb, axis=-1) < 0.02)
    assert white.mean() > 0.05, "no white card"
