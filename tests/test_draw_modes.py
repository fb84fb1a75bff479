"""model:drawMode stand-ins as usdview draws them, checked by pixel: bounds edges through the
projected corners of the model's bound in model:drawModeColor, origin axes in it, cards textured
the right way round (box, cross, fromTexture), and the geometry drawn where the mode does not apply."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from pxr import Gf, Kind, Sdf, Usd, UsdGeom

from renderer.camera import camera_view
from renderer.options import RenderOptions
from tests.conftest import save_failure_images

pytestmark = pytest.mark.gl
SIZE = 200  # pixels a side; the orthographic camera sees x, y in [-2.5, 2.5]: 40 pixels per unit
QUADRANTS = {"top-left": (1, 0, 0), "top-right": (0, 1, 0), "bottom-left": (0, 0, 1), "bottom-right": (1, 1, 1)}


def new_stage(path: Path) -> Usd.Stage:
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    camera = UsdGeom.Camera.Define(stage, "/Camera")
    camera.CreateProjectionAttr(UsdGeom.Tokens.orthographic)
    camera.CreateHorizontalApertureAttr(50.0)  # tenths of a unit
    camera.CreateVerticalApertureAttr(50.0)
    camera.CreateClippingRangeAttr(Gf.Vec2f(1.0, 100.0))
    camera.AddTranslateOp().Set(Gf.Vec3d(0, 0, 20))
    return stage


def model(stage: Usd.Stage, mode: str, color=(1.0, 0.5, 0.0), component: bool = True, **attrs) -> Usd.Prim:
    """/Model: a cube of side 2 at the origin (red), drawn in `mode`."""
    prim = UsdGeom.Xform.Define(stage, "/Model").GetPrim()
    if component:
        Usd.ModelAPI(prim).SetKind(Kind.Tokens.component)
    api = UsdGeom.ModelAPI.Apply(prim)
    api.CreateModelDrawModeAttr(mode)
    api.CreateModelDrawModeColorAttr(Gf.Vec3f(*color))
    for name, value in attrs.items():
        prim.CreateAttribute(f"model:{name}", Sdf.ValueTypeNames.Asset if "Texture" in name else Sdf.ValueTypeNames.Token).Set(value)
    cube = UsdGeom.Cube.Define(stage, "/Model/Geometry")
    cube.CreateDisplayColorAttr([Gf.Vec3f(1, 0, 0)])
    return prim


def render(engine, path: Path) -> tuple[np.ndarray, np.ndarray]:
    result = engine.render(str(path), RenderOptions(width=SIZE, height=SIZE, reflections="none", msaa=1))
    return result.image, camera_view(result.frame.cameras["/Camera"], SIZE, SIZE).view_projection


def at(image: np.ndarray, vp: np.ndarray, point) -> np.ndarray:
    clip = vp.astype(np.float64) @ np.append(np.asarray(point, np.float64), 1.0)
    x, y = (clip[0] / clip[3] + 1) / 2 * SIZE, (1 - clip[1] / clip[3]) / 2 * SIZE
    return image[min(int(y), SIZE - 1), min(int(x), SIZE - 1), :3]


def line_colour(image: np.ndarray, vp: np.ndarray, point, across: int, reach: int = 3) -> np.ndarray:
    """The colour of a one-pixel line through `point`: the background (the pixel `reach` + 1 away)
    plus the sum of every pixel's difference from it within `reach` pixels across the line (axis
    `across`: 0 for a vertical line, 1 for a horizontal one), which a line's coverage split
    between neighbouring pixels leaves whole."""
    clip = vp.astype(np.float64) @ np.append(np.asarray(point, np.float64), 1.0)
    x, y = int((clip[0] / clip[3] + 1) / 2 * SIZE), int((1 - clip[1] / clip[3]) / 2 * SIZE)
    window = image[y, x - reach:x + reach + 1, :3] if across == 0 else image[y - reach:y + reach + 1, x, :3]
    background = image[y, x + reach + 1, :3] if across == 0 else image[y + reach + 1, x, :3]
    return background + (window - background).sum(axis=0)


def is_background(rgb: np.ndarray) -> bool:
    return float(rgb.max() - rgb.min()) < 0.02  # the fallback sky's grey


def quadrant_texture(path: Path, corner_size: int = 8) -> None:
    """An sRGB PNG of four flat quadrants (QUADRANTS, top row first)."""
    pixels = np.zeros((2 * corner_size, 2 * corner_size, 3), np.uint8)
    for name, colour in QUADRANTS.items():
        rows = slice(0, corner_size) if name.startswith("top") else slice(corner_size, None)
        cols = slice(0, corner_size) if name.endswith("left") else slice(corner_size, None)
        pixels[rows, cols] = np.array(colour, np.uint8) * 255
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(2 * corner_size, 2 * corner_size, 3, oiio.UINT8))
    out.write_image(pixels)
    out.close()


def dominant(rgb: np.ndarray) -> tuple[float, float, float]:
    """The colour normalised by its largest channel, rounded to 0 or 1 at 0.5."""
    return tuple(float(v) for v in (rgb / max(float(rgb.max()), 1e-6) > 0.5))


def test_bounds_draw_the_edges_of_the_bound_in_the_draw_mode_color(engine, tmp_path):
    """Seen from +z the box's edges run between the projected corners (+-1, +-1), exactly in
    drawModeColor (lines are unlit); its inside shows the background: the cube is not drawn."""
    path = tmp_path / "bounds.usda"
    stage = new_stage(path)
    model(stage, "bounds")
    stage.GetRootLayer().Save()
    image, vp = render(engine, path)
    # points on the vertical edges (near the corners and halfway) and on the horizontal ones
    vertical = [(x, y, 1.0) for x in (-1, 1) for y in (-0.9, 0.0, 0.9)]
    horizontal = [(x, y, 1.0) for y in (-1, 1) for x in (-0.9, 0.0, 0.9)]
    colours = [line_colour(image, vp, p, 0) for p in vertical] + [line_colour(image, vp, p, 1) for p in horizontal]
    if not all(np.allclose(c, (1.0, 0.5, 0.0), atol=0.01) for c in colours) or not is_background(at(image, vp, (0, 0, 1))):
        save_failure_images("draw-mode-bounds", image)
    assert all(np.allclose(c, (1.0, 0.5, 0.0), atol=0.01) for c in colours), colours
    assert is_background(at(image, vp, (0, 0, 1))) and is_background(at(image, vp, (0.5, 0.5, 1)))
    assert engine.load(str(path)).stage.warnings == []


def test_origin_draws_three_unit_axes_in_the_draw_mode_color(engine, tmp_path):
    """+X and +Y run one unit from the model's origin (moved to (-1, -1)) in drawModeColor, and
    stop there; -X is empty."""
    path = tmp_path / "origin.usda"
    stage = new_stage(path)
    UsdGeom.Xformable(model(stage, "origin", color=(0.0, 1.0, 1.0))).AddTranslateOp().Set(Gf.Vec3d(-1, -1, 0))
    stage.GetRootLayer().Save()
    image, vp = render(engine, path)
    axes = ([line_colour(image, vp, p, 1) for p in ((-0.5, -1, 0), (-0.1, -1, 0))]
            + [line_colour(image, vp, p, 0) for p in ((-1, -0.5, 0), (-1, -0.1, 0))])
    if not all(np.allclose(c, (0.0, 1.0, 1.0), atol=0.01) for c in axes):
        save_failure_images("draw-mode-origin", image)
    assert all(np.allclose(c, (0.0, 1.0, 1.0), atol=0.01) for c in axes), axes
    assert all(is_background(at(image, vp, p)) for p in ((-1.5, -1, 0), (0.2, -1, 0), (-1, 0.2, 0), (0, 0, 0)))


@pytest.mark.parametrize("geometry", ["box", "cross"])
def test_cards_show_their_texture_the_right_way_round(engine, tmp_path, geometry):
    """A +Z card texture only: the Z cards alone are drawn, the +Z one seen from +z with its
    image upright and unmirrored (quadrant colours where the image puts them), over the whole
    bound's face; beside the bound is background."""
    texture = tmp_path / "front.png"
    quadrant_texture(texture)
    path = tmp_path / f"cards-{geometry}.usda"
    stage = new_stage(path)
    model(stage, "cards", cardGeometry=geometry, cardTextureZPos=Sdf.AssetPath("./front.png"))
    stage.GetRootLayer().Save()
    image, vp = render(engine, path)
    z = 1.0 if geometry == "box" else 0.0
    seen = {name: dominant(at(image, vp, (0.5 * (1 if "right" in name else -1), 0.5 * (1 if "top" in name else -1), z)))
            for name in QUADRANTS}
    if seen != QUADRANTS:
        save_failure_images(f"draw-mode-cards-{geometry}", image)
    assert seen == {name: tuple(map(float, c)) for name, c in QUADRANTS.items()}
    assert is_background(at(image, vp, (1.5, 0, 0))) and is_background(at(image, vp, (0, -1.5, 0)))
    items = engine.load(str(path)).stage.evaluate(0.0).items
    assert sorted(item.path for item in items) == ["/Model.cardsZNeg", "/Model.cardsZPos"]


def test_cards_without_textures_are_drawn_in_the_draw_mode_color(engine, tmp_path):
    path = tmp_path / "plain-cards.usda"
    stage = new_stage(path)
    model(stage, "cards", color=(0.0, 0.0, 1.0))
    stage.GetRootLayer().Save()
    image, vp = render(engine, path)
    assert dominant(at(image, vp, (0.3, 0.3, 0))) == (0.0, 0.0, 1.0)
    assert len(engine.load(str(path)).stage.evaluate(0.0).items) == 6


def test_from_texture_places_the_card_by_its_world_to_screen_matrix(engine, tmp_path):
    """worldtoscreen = diag(0.5, -0.5, 1, 1) (row vectors; screen y runs down, as a camera's does):
    the card spans x, y in [-2, 2] at z 0, facing +z."""
    texture = tmp_path / "placed.exr"
    pixels = np.ones((4, 4, 4), np.float32) * np.array([0.0, 1.0, 0.0, 1.0], np.float32)
    spec = oiio.ImageSpec(4, 4, 4, oiio.FLOAT)
    spec.attribute("worldtoscreen", oiio.TypeDesc("matrix"), tuple(np.diag([0.5, -0.5, 1.0, 1.0]).ravel()))
    out = oiio.ImageOutput.create(str(texture))
    out.open(str(texture), spec)
    out.write_image(pixels)
    out.close()
    path = tmp_path / "from-texture.usda"
    stage = new_stage(path)
    model(stage, "cards", cardGeometry="fromTexture", cardTextureZPos=Sdf.AssetPath("./placed.exr"))
    stage.GetRootLayer().Save()
    image, vp = render(engine, path)
    assert dominant(at(image, vp, (1.8, 1.8, 0))) == (0.0, 1.0, 0.0)
    assert dominant(at(image, vp, (-1.8, -1.8, 0))) == (0.0, 1.0, 0.0)
    assert is_background(at(image, vp, (2.3, 0, 0)))


def test_a_draw_mode_on_a_prim_that_is_not_a_component_draws_the_geometry(engine, tmp_path):
    """usdview applies a draw mode to components (or with model:applyDrawMode) only."""
    path = tmp_path / "not-component.usda"
    stage = new_stage(path)
    model(stage, "bounds", component=False)
    stage.GetRootLayer().Save()
    image, vp = render(engine, path)
    assert dominant(at(image, vp, (0, 0, 1))) == (1.0, 0.0, 0.0)
    assert len(engine.load(str(path)).stage.evaluate(0.0).lines) == 0
