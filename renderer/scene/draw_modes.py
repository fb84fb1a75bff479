"""UsdGeomModelAPI draw modes, drawn as usdview (UsdImaging's draw mode adapter) draws them.

A model whose computed model:drawMode is origin, bounds or cards, and that is a component or has
model:applyDrawMode, is drawn as a stand-in instead of its descendants (elsewhere the mode does
not apply and its geometry is drawn, as in usdview):
  bounds  the 12 edges of its untransformed bound (a BBoxCache of the default, proxy and render
          purposes, extentsHint used) as lines in model:drawModeColor;
  origin  three unit lines from its origin along its +X, +Y and +Z, in model:drawModeColor;
  cards   quads on that bound, one per axis direction: `cross` (the default) through the bound's
          centre, `box` on its faces, each textured with its model:cardTexture{X,Y,Z}{Pos,Neg}
          (rgb diffuse, alpha opacity; roughness 1; back faces culled). An axis with a texture on
          one side only shows it, mirrored, on both; axes with none are left out; with no texture
          at all every side is drawn in model:drawModeColor. `fromTexture` places each textured
          card by the inverse of its image's `worldtoscreen` metadata, corners (+-1, +-1, 0).
Lines are drawn by the frame pass only (captures, shadows and reflections do not see them).
"""

from __future__ import annotations

import itertools

import numpy as np
import OpenImageIO as oiio
from pxr import Usd, UsdGeom

from .assets import TextureCatalog, asset_attribute_path
from .mesh import GeometryArrays
from .types import Material, TextureRef, Vec3, vec3

STANDIN_MODES = (UsdGeom.Tokens.origin, UsdGeom.Tokens.bounds, UsdGeom.Tokens.cards)
BOUND_PURPOSES = [UsdGeom.Tokens.default_, UsdGeom.Tokens.proxy, UsdGeom.Tokens.render]
DEFAULT_COLOR: Vec3 = (0.18, 0.18, 0.18)  # UsdGeomModelAPI's model:drawModeColor fallback
# the 12 edges of a box as pairs of corner indices (corner k has bit 0 -> x, bit 1 -> y, bit 2 -> z)
BOX_EDGES = [(a, b) for a, b in itertools.combinations(range(8), 2) if bin(a ^ b).count("1") == 1]
# the six card faces in usdview's order: (name, axis, sign)
CARD_FACES = (("XPos", 0, 1), ("XNeg", 0, -1), ("YPos", 1, 1), ("YNeg", 1, -1), ("ZPos", 2, 1), ("ZNeg", 2, -1))
# which corner of the bound (1: max, 0: min) each card corner takes on the two axes across it
CARD_CORNERS = np.array([
    [[0, 1, 1], [0, 0, 1], [0, 0, 0], [0, 1, 0]], [[0, 0, 1], [0, 1, 1], [0, 1, 0], [0, 0, 0]],
    [[0, 0, 1], [1, 0, 1], [1, 0, 0], [0, 0, 0]], [[1, 0, 1], [0, 0, 1], [0, 0, 0], [1, 0, 0]],
    [[1, 1, 0], [0, 1, 0], [0, 0, 0], [1, 0, 0]], [[0, 1, 0], [1, 1, 0], [1, 0, 0], [0, 0, 0]]])
QUAD_UVS = np.array([[1, 1], [0, 1], [0, 0], [1, 0]], np.float32)  # st of a card's corners, unflipped
FROM_TEXTURE_CORNERS = np.array([[-1, -1, 0], [-1, 1, 0], [1, 1, 0], [1, -1, 0]], np.float64)
FROM_TEXTURE_UVS = np.array([[0, 1], [0, 0], [1, 0], [1, 1]], np.float32)


def applied_draw_mode(prim: Usd.Prim) -> str | None:
    """The stand-in usdview draws for `prim` (one of STANDIN_MODES), None where its geometry is drawn."""
    if not prim.IsModel() or prim.IsPseudoRoot():
        return None
    model = UsdGeom.ModelAPI(prim)
    mode = str(model.ComputeModelDrawMode())
    if mode not in STANDIN_MODES:
        return None
    apply = model.GetModelApplyDrawModeAttr().Get()
    return mode if apply or prim.IsComponent() else None


def draw_mode_color(prim: Usd.Prim, time: Usd.TimeCode) -> Vec3:
    value = UsdGeom.ModelAPI(prim).GetModelDrawModeColorAttr().Get(time)
    return vec3(value) if value is not None else DEFAULT_COLOR


def model_bound(prim: Usd.Prim, time: Usd.TimeCode) -> tuple[np.ndarray, np.ndarray] | None:
    """(min, max) of the model's untransformed bound, None when empty."""
    box = UsdGeom.BBoxCache(time, BOUND_PURPOSES, useExtentsHint=True).ComputeUntransformedBound(prim).ComputeAlignedBox()
    if box.IsEmpty():
        return None
    return np.array(box.GetMin(), np.float64), np.array(box.GetMax(), np.float64)


def box_lines(world: np.ndarray, lo, hi, color) -> np.ndarray:
    """(24, 6) float32 line vertices (world position, colour) of the edges of a box under `world`."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    corners = np.array([[hi[0] if k & 1 else lo[0], hi[1] if k & 2 else lo[1], hi[2] if k & 4 else lo[2], 1.0] for k in range(8)])
    return lines_under(world, corners[[i for edge in BOX_EDGES for i in edge], :3], color)


def origin_lines(world: np.ndarray, color) -> np.ndarray:
    """(6, 6) float32 line vertices of the three unit axes of `world`'s frame."""
    return lines_under(world, np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 1, 0], [0, 0, 0], [0, 0, 1]], np.float64), color)


def lines_under(world: np.ndarray, points: np.ndarray, color) -> np.ndarray:
    """Line vertices (world position, colour) of object-space `points` (pairs) under `world`."""
    moved = points @ np.asarray(world, np.float64)[:3, :3].T + np.asarray(world, np.float64)[:3, 3]
    return np.hstack([moved, np.tile(np.asarray(color, np.float64), (len(points), 1))]).astype(np.float32)


def quad(corners: np.ndarray, uvs: np.ndarray) -> GeometryArrays:
    """Two counter-clockwise triangles (0, 1, 2), (0, 2, 3) of a planar quad, its face normal."""
    normal = np.cross(corners[1] - corners[0], corners[2] - corners[0])
    normal /= max(float(np.linalg.norm(normal)), 1e-30)
    return GeometryArrays(positions=corners.astype(np.float32), normals=np.tile(normal, (4, 1)).astype(np.float32),
                          indices=np.array([[0, 1, 2], [0, 2, 3]], np.uint32), uvs=uvs.astype(np.float32))


def card_corners(face: int, lo: np.ndarray, hi: np.ndarray, cross: bool) -> np.ndarray:
    """The four corners of card `face` (CARD_FACES index) in usdview's order (counter-clockwise seen
    from the side it faces), through the bound's centre (`cross`) or on its face."""
    _, axis, sign = CARD_FACES[face]
    level = 0.5 * (lo[axis] + hi[axis]) if cross else (hi[axis] if sign > 0 else lo[axis])
    corners = np.where(CARD_CORNERS[face] == 1, hi, lo).astype(np.float64)
    corners[:, axis] = level
    return corners


def card_uvs(face: int, own: bool) -> np.ndarray:
    """st of card `face` (CARD_FACES index): its own texture unflipped, or the opposite side's
    mirrored (in s; Z cards in t, and ZNeg's own in both, as usdview does)."""
    flip_s, flip_t = {4: (False, not own), 5: (True, own)}.get(face, (not own, False))
    uvs = QUAD_UVS.copy()
    if flip_s:
        uvs[:, 0] = 1 - uvs[:, 0]
    if flip_t:
        uvs[:, 1] = 1 - uvs[:, 1]
    return uvs


def card_material(path: str, color: Vec3, texture: str | None) -> Material:
    """A card's surface: the texture's rgb as diffuse and alpha as opacity, else `color`; roughness 1."""
    if texture is None:
        return Material(path=path, diffuse=color, roughness=1.0)
    return Material(path=path, diffuse=color, roughness=1.0,
                    textures={"diffuseColor": TextureRef(texture), "opacity": TextureRef(texture, channel="a")})


def card_textures(prim: Usd.Prim, time: Usd.TimeCode, textures: TextureCatalog) -> list[str | None]:
    """The readable file of each CARD_FACES texture (None: none authored, or unreadable with a warning)."""
    files = []
    for name, _, _ in CARD_FACES:
        attr = prim.GetAttribute(f"model:cardTexture{name}")
        path = asset_attribute_path(attr, time) if attr else None
        files.append(textures.check(path, str(prim.GetPath())) if path else None)
    return files


def cards(prim: Usd.Prim, time: Usd.TimeCode, textures: TextureCatalog) -> list[tuple[str, GeometryArrays, Material]]:
    """(face name, quad, material) of each card of a `cards` model, in CARD_FACES order; empty
    when the model has no bound (or, fromTexture, no placeable texture)."""
    path = str(prim.GetPath())
    color = draw_mode_color(prim, time)
    files = card_textures(prim, time, textures)
    geometry = UsdGeom.ModelAPI(prim).GetModelCardGeometryAttr().Get(time) or UsdGeom.Tokens.cross
    if geometry == UsdGeom.Tokens.fromTexture:
        placed = [(name, file, world_to_screen(file)) for (name, _, _), file in zip(CARD_FACES, files) if file]
        return [(name, quad(screen_corners(matrix), FROM_TEXTURE_UVS), card_material(f"{path}/cards{name}", color, file))
                for name, file, matrix in placed if matrix is not None]
    bound = model_bound(prim, time)
    if bound is None:
        return []
    lo, hi = bound
    axes = [files[2 * a] is not None or files[2 * a + 1] is not None for a in range(3)]
    if not any(axes):
        axes = [True, True, True]
    out = []
    for face, (name, axis, _) in enumerate(CARD_FACES):
        if not axes[axis]:
            continue
        own = files[face] is not None
        file = files[face] if own else files[face ^ 1]
        corners = card_corners(face, lo, hi, geometry != UsdGeom.Tokens.box)
        out.append((name, quad(corners, card_uvs(face, own)), card_material(f"{path}/cards{name}", color, file)))
    return out


def world_to_screen(file: str) -> np.ndarray | None:
    """The image's `worldtoscreen` metadata as a 4 x 4 matrix (row vectors: p M), None if absent."""
    image = oiio.ImageInput.open(file)
    if image is None:
        return None
    try:
        value = image.spec().getattribute("worldtoscreen")
    finally:
        image.close()
    if value is None or np.size(value) != 16:
        return None
    return np.asarray(value, np.float64).reshape(4, 4)


def screen_corners(matrix: np.ndarray) -> np.ndarray:
    """Screen corners (+-1, +-1, 0) carried back by the inverse of `matrix` (row vectors, w divided)."""
    points = np.hstack([FROM_TEXTURE_CORNERS, np.ones((4, 1))]) @ np.linalg.inv(matrix)
    return points[:, :3] / points[:, 3:4]
