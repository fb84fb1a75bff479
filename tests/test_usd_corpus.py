"""Every entry that ../shared/usd-corpus/README.md lists (real public USD assets, usdview's
screenshots beside them) renders: not black, not one flat colour, wherever it draws anything; and
not grey where its reference screenshot is coloured."""

from __future__ import annotations

import functools
import re
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from renderer.encode import to_srgb8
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
    "test_assets/AlphaBlendModeTest/AlphaBlendModeTest.usd": {"asset"},  # its normal maps' files are not in the corpus
}


PICTURE_FOLDERS = ("screenshots", "screenshot", "thumbnails", "media")
PICTURE_SUFFIXES = (".png", ".jpg", ".jpeg")


def reference_picture(corpus: Path, entry: str) -> Path | None:
    """The picture in a screenshot folder beside the entry (or above it) whose name best matches the
    entry's: its stem in the picture's name, else the folder's first picture."""
    stem = Path(entry).stem.lower()
    for folder in (corpus / entry).parents:
        pictures = sorted(p for name in PICTURE_FOLDERS for p in (folder / name).glob("*") if p.suffix.lower() in PICTURE_SUFFIXES)
        pictures += sorted(p for p in folder.glob("thumbnail*") if p.suffix.lower() in PICTURE_SUFFIXES)
        if pictures:
            return next((p for p in pictures if stem in p.stem.lower()), pictures[0])
        if folder == corpus:
            return None
    return None


def picture_pixels(path: Path) -> np.ndarray:
    """An image file as (H, W, 3) uint8 display RGB (grey repeated; alpha dropped)."""
    pixels = oiio.ImageBuf(str(path)).get_pixels(oiio.UINT8)
    return np.repeat(pixels[..., :1], 3, axis=2) if pixels.shape[2] < 3 else pixels[..., :3]


# Colour against the reference: the mean display chroma (max - min of R, G, B, 0 to 1) of the most
# chromatic CHROMA_TOP of a picture's pixels, which framing (how much of the picture the asset
# covers) changes little while the coloured parts cover that much of it. Where the reference's is
# at least COLOURED, ours is at least CHROMA_RATIO of it: a grey frame's is under 0.01.
CHROMA_TOP = 0.05
COLOURED = 0.1
CHROMA_RATIO = 0.25
# entries whose reference is coloured by what the asset does not hold, or frames it apart
FRAMED_APART = "its thumbnail frames the cubes; the stage's camera (which we draw through) sees them a few pixels across"
NOT_COLOURED_HERE = {
    "test_assets/_common/teapot.usda": "the reference's colour is usdview's background photograph; the teapot is white",
    "test_assets/TextureCoordinateTest/TextureCoordinateTestMaterialX.usda":
        "the reference is the UsdPreviewSurface variant's, tinted by its textures' scale; this variant's .mtlx "
        "feeds the black and white template to base_color as it is",
    **{folder: FRAMED_APART for folder in ("test_assets/foundation/stage_configuration/framesPerSecond/",
                                           "test_assets/foundation/stage_configuration/framesPerSecond_timeCodesPerSecond_mixed/",
                                           "test_assets/foundation/stage_configuration/timeCodesPerSecond/")},
}


def top_chroma(pixels: np.ndarray) -> float:
    """The mean display chroma of the CHROMA_TOP most chromatic pixels of (H, W, 3) uint8 RGB."""
    rgb = np.asarray(pixels, np.int16)
    chroma = (rgb.max(axis=2) - rgb.min(axis=2)).ravel() / 255.0
    count = max(1, int(chroma.size * CHROMA_TOP))
    return float(np.partition(chroma, chroma.size - count)[-count:].mean())


@functools.cache
def reference_chroma(path: Path) -> float:
    return top_chroma(picture_pixels(path))


def not_coloured_here(entry: str) -> str | None:
    """Why the entry is not held to its reference's colour (NOT_COLOURED_HERE), or None."""
    return next((why for key, why in NOT_COLOURED_HERE.items() if entry == key or entry.startswith(key)), None)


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
    reference = reference_picture(CORPUS, entry)
    if reference is not None:
        ours, theirs = top_chroma(to_srgb8(result.image, alpha=False)), reference_chroma(reference)
        figures = (f"{entry}: chroma {ours:.3f} against {theirs:.3f} in {reference.relative_to(CORPUS)} "
                   f"(mean of the top {CHROMA_TOP:.0%} of pixels)")
        held = theirs >= COLOURED and not_coloured_here(entry) is None
        assert not held or ours >= CHROMA_RATIO * theirs, f"{figures}: grey where the reference is coloured"
        if not_coloured_here(entry):
            assert ours < CHROMA_RATIO * theirs, f"{figures}: coloured now; NOT_COLOURED_HERE says {not_coloured_here(entry)}"


def test_known_warnings_name_corpus_entries():
    assert set(KNOWN_WARNINGS) <= set(corpus_entries())
    assert all(any(e == key or e.startswith(key) for e in corpus_entries()) for key in NOT_COLOURED_HERE)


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
