"""Cube render targets: an RGBA16F colour cube (with an optional mip chain) and a depth cube,
attached layered (all six faces, `gl_Layer` picks one) and per face (for six-pass capture).

moderngl cannot attach a cube texture to a framebuffer, so the framebuffers are made with raw GL
and wrapped with `ctx.detect_framebuffer`; such a wrapper reports size 0, so callers set the
viewport themselves (`CubeTarget.use`).
"""

from __future__ import annotations

import math

import moderngl
import numpy as np

from .context import (
    GL_COLOR_ATTACHMENT0,
    GL_DEPTH_ATTACHMENT,
    GL_FRAMEBUFFER,
    GL_FRAMEBUFFER_COMPLETE,
    GLFailure,
    RawGL,
    check_gl,
)


def mip_count(size: int) -> int:
    """Levels from size x size down to 1 x 1: floor(log2(size)) + 1."""
    return int(math.floor(math.log2(size))) + 1


class CubeTarget:
    """A colour cube + depth cube of `size` texels a side, attachable layered or per face (either
    cube may be left out: a shadow cube has no colour, a prefiltered mip chain no depth)."""

    def __init__(self, ctx: moderngl.Context, size: int, label: str, with_color: bool = True,
                 color_mips: bool = False, dtype: str = "f2", with_depth: bool = True):
        self.ctx = ctx
        self.size = size
        self.label = label
        self._raw = RawGL.get()
        self.levels = mip_count(size) if color_mips else 1
        self.color = None
        if with_color:
            self.color = ctx.texture_cube((size, size), 4, dtype=dtype)
            if self.levels > 1:
                self.color.build_mipmaps(0, self.levels - 1)  # allocates the chain; contents are rewritten
            self.color.filter = (moderngl.LINEAR_MIPMAP_LINEAR if self.levels > 1 else moderngl.LINEAR, moderngl.LINEAR)
            _label(self.color, f"{label}.color")
        self.depth = None
        if with_depth:
            self.depth = ctx.depth_texture_cube((size, size))
            _label(self.depth, f"{label}.depth")
        self._fbo_ids: list[int] = []
        self.layered = self._framebuffer(layer=None, level=0)
        self.faces = [self._framebuffer(layer=f, level=0) for f in range(6)]
        self._level_fbos: dict[int, moderngl.Framebuffer] = {}
        self._face_level_fbos: dict[tuple[int, int], moderngl.Framebuffer] = {}  # (face, level) → colour-only

    def _framebuffer(self, layer: int | None, level: int, depth: bool = True) -> moderngl.Framebuffer:
        raw = self._raw
        fbo = raw.gen_framebuffer()
        self._fbo_ids.append(fbo)
        raw.glBindFramebuffer(GL_FRAMEBUFFER, fbo)
        attachments = []
        if self.color is not None:
            attachments.append((GL_COLOR_ATTACHMENT0, self.color.glo, level))
        if depth and self.depth is not None:
            attachments.append((GL_DEPTH_ATTACHMENT, self.depth.glo, 0))
        for attachment, texture, tex_level in attachments:
            if layer is None:
                raw.glFramebufferTexture(GL_FRAMEBUFFER, attachment, texture, tex_level)
            else:
                raw.glFramebufferTextureLayer(GL_FRAMEBUFFER, attachment, texture, tex_level, layer)
        status = raw.glCheckFramebufferStatus(GL_FRAMEBUFFER)
        raw.glBindFramebuffer(GL_FRAMEBUFFER, 0)
        if status != GL_FRAMEBUFFER_COMPLETE:
            raise GLFailure(f"framebuffer '{self.label}' (layer {layer}, level {level}) incomplete: status 0x{status:x}")
        check_gl(self.ctx, f"framebuffer '{self.label}'")
        wrapper = self.ctx.detect_framebuffer(fbo)
        # detect_framebuffer queries attachments this framebuffer does not have, which leaves a
        # benign GL_INVALID_OPERATION on Mesa: drained here so it is not blamed on a later pass
        _ = self.ctx.error
        return wrapper

    def color_level(self, level: int) -> moderngl.Framebuffer:
        """A layered colour-only framebuffer of mip `level` (for prefiltering)."""
        if level not in self._level_fbos:
            self._level_fbos[level] = self._framebuffer(layer=None, level=level, depth=False)
        return self._level_fbos[level]

    def read_faces(self) -> np.ndarray:
        """Level 0 of the colour cube as (6, size, size, 4) float32, `faces` layout (row 0 first)."""
        assert self.color is not None, "a depth-only target has no colour to read"
        data = [np.frombuffer(self.color.read(face=f, alignment=1), np.dtype(self.color.dtype)) for f in range(6)]
        return np.stack(data).reshape(6, self.size, self.size, 4).astype(np.float32)

    def read_level(self, level: int) -> np.ndarray:
        """Mip `level` of the colour cube as (6, side, side, 4) float32."""
        if level == 0:
            return self.read_faces()
        side = self.level_size(level)
        faces = []
        for face in range(6):
            # made once and kept (a new one per read accumulated until release: 18 per mip bake)
            fbo = self._face_level_fbos.get((face, level))
            if fbo is None:
                fbo = self._face_level_fbos[(face, level)] = self._framebuffer(layer=face, level=level, depth=False)
            data = fbo.read(viewport=(0, 0, side, side), components=4, dtype="f4")
            faces.append(np.frombuffer(data, np.float32).reshape(side, side, 4))
        return np.stack(faces)

    def level_size(self, level: int) -> int:
        return max(1, self.size >> level)

    def use(self, fbo: moderngl.Framebuffer, level: int = 0) -> None:
        fbo.use()
        side = self.level_size(level)
        self.ctx.viewport = (0, 0, side, side)

    @property
    def nbytes(self) -> int:
        """GPU memory of the textures: RGBA16F is 8 B/texel (x 4/3 with mips), depth 4 B/texel."""
        color = 0 if self.color is None else sum(6 * self.level_size(m) ** 2 * 8 for m in range(self.levels))
        return color + (0 if self.depth is None else 6 * self.size * self.size * 4)

    def release(self) -> None:
        leave_framebuffers(self.ctx, [self.layered, *self.faces, *self._level_fbos.values(), *self._face_level_fbos.values()])
        for fbo in self._fbo_ids:
            self._raw.delete_framebuffer(fbo)
        self._fbo_ids.clear()
        for texture in (self.color, self.depth):
            if texture is not None:
                texture.release()


def leave_framebuffers(ctx: moderngl.Context, framebuffers) -> None:
    """Bind a 1 x 1 idle framebuffer if one of `framebuffers` is bound: moderngl re-binds its
    notion of the current framebuffer after creating another one, and re-binding a deleted
    framebuffer name is GL_INVALID_OPERATION."""
    current = ctx.fbo
    if current is None or not any(current is fbo for fbo in framebuffers):
        return
    if not isinstance(ctx.extra, dict):
        ctx.extra = {}
    idle = ctx.extra.get("idle_framebuffer")
    if idle is None:
        idle = ctx.extra["idle_framebuffer"] = ctx.framebuffer([ctx.renderbuffer((1, 1))])
    idle.use()


def write_masks(fbo: moderngl.Framebuffer, color: bool, depth: bool) -> None:
    """Whether draws into `fbo` write colour and depth. moderngl applies a framebuffer's masks when
    it binds it, so `fbo` is bound again, the viewport kept."""
    viewport = fbo.ctx.viewport
    fbo.color_mask = (color,) * 4
    fbo.depth_mask = depth
    fbo.use()
    fbo.ctx.viewport = viewport


def _label(obj, text: str) -> None:
    try:
        obj.label = text
    except Exception:  # labels are a debugging aid; drivers without KHR_debug ignore them
        pass
