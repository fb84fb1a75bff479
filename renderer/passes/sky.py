"""The static sky: the DomeLight's radiance as a cube map (from its lat-long texture or its
constant colour), its SH9 for diffuse lighting, a GGX-prefiltered mip chain when rough surfaces
need one, and the background draw behind frames."""

from __future__ import annotations

import moderngl
import numpy as np

from ..capture.prefilter import Prefilter
from ..cubemap.sh import radiance_sh9
from ..gl.constants import TextureUnit
from ..gl.framebuffer import CubeTarget
from ..gl.shaders import load_program
from ..gl.uniforms import gl_matrix, uniform
from ..gpu_scene import load_texture_pixels
from ..scene.types import Sky
from ..shading.targets import LAYER_EXTENSION

MIN_CUBE_SIZE, MAX_CUBE_SIZE = 32, 1024


def sky_cube_size(texture_width: int | None) -> int:
    """A lat-long W texels wide covers 90 degrees per W/4 texels: a face of W/4, a power of two."""
    if not texture_width:
        return MIN_CUBE_SIZE
    size = 1 << max(0, (texture_width // 4).bit_length() - 1)
    return int(np.clip(size, MIN_CUBE_SIZE, MAX_CUBE_SIZE))


class SkyEnvironment:
    """GPU resources of one scene's sky."""

    def __init__(self, ctx: moderngl.Context, sky: Sky | None, programs: SkyPrograms):
        self.ctx = ctx
        self.programs = programs
        radiance = tuple(sky.radiance) if sky else (0.0, 0.0, 0.0)
        pixels = load_texture_pixels(sky.texture_file, "raw") if sky and sky.texture_file else None
        self.size = sky_cube_size(pixels.shape[1] if pixels is not None else None)
        self.base = CubeTarget(ctx, self.size, "sky.base")
        latlong = None
        program = programs.to_cube
        uniform(program, "u_skyColor").value = radiance
        uniform(program, "u_hasTexture").value = pixels is not None
        uniform(program, "u_worldToDome").value = tuple(np.asarray(sky.world_to_local if sky else np.eye(3), np.float32).T.ravel())
        if pixels is not None:
            latlong = ctx.texture((pixels.shape[1], pixels.shape[0]), 4, pixels.astype(np.float32).tobytes(), dtype="f4")
            latlong.repeat_y = False
            latlong.use(0)
            uniform(program, "u_latlong").value = 0
            uniform(program, "u_latlongSize").value = (float(pixels.shape[1]), float(pixels.shape[0]))
        self.base.use(self.base.layered)
        ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE | moderngl.BLEND)
        programs.to_cube_vao.render(moderngl.TRIANGLES, vertices=3, instances=6)
        if latlong is not None:
            latlong.release()
        self.faces = self.base.read_faces()  # (6, n, n, 4) radiance
        # the dome's diffuse lighting, scaled by its inputs:diffuse
        self.sh = radiance_sh9(self.faces) * (sky.diffuse if sky else 1.0)
        self.filtered: CubeTarget | None = None

    @property
    def cube(self) -> moderngl.TextureCube:
        target = self.filtered if self.filtered is not None else self.base
        assert target.color is not None  # both targets are made with a colour cube
        return target.color

    @property
    def levels(self) -> int:
        return self.filtered.levels if self.filtered is not None else 1

    def ensure_prefiltered(self, prefilter: Prefilter) -> None:
        """Build the GGX mip chain once (the sky is static)."""
        if self.filtered is None:
            self.filtered = CubeTarget(self.ctx, self.size, "sky.prefiltered", color_mips=True, with_depth=False)
            assert self.base.color is not None
            prefilter.run(self.base.color, self.size, self.filtered)

    def draw_background(self, inverse_view_projection: np.ndarray) -> None:
        program = self.programs.background
        self.cube.use(TextureUnit.SKY)
        uniform(program, "u_skyCube").value = TextureUnit.SKY
        if "u_skyLevels" in program:
            uniform(program, "u_skyLevels").value = float(self.levels)
        uniform(program, "u_inverseViewProj").value = gl_matrix(inverse_view_projection)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.depth_func = "<="
        self.programs.background_vao.render(moderngl.TRIANGLES, vertices=3)
        self.ctx.depth_func = "<"

    @property
    def nbytes(self) -> int:
        return self.base.nbytes + (self.filtered.nbytes if self.filtered else 0)

    def release(self) -> None:
        self.base.release()
        if self.filtered is not None:
            self.filtered.release()


class SkyPrograms:
    """The sky's shader programs, compiled once per context."""

    def __init__(self, ctx: moderngl.Context):
        self.to_cube = load_program(ctx, "cubemap_fill.vert", "sky_to_cube.frag", extensions=LAYER_EXTENSION)
        self.to_cube_vao = ctx.vertex_array(self.to_cube, [])
        self.background = load_program(ctx, "sky_background.vert", "sky_background.frag")
        self.background_vao = ctx.vertex_array(self.background, [])

    def release(self) -> None:
        for obj in (self.to_cube_vao, self.to_cube, self.background_vao, self.background):
            obj.release()
