// Depth-only passes (shadow maps): the depth the rasteriser writes. A cutout's program (CUTOUT,
// renderer/shading/programs.py DepthPrograms) discards the texels of coverage 0, as its colour
// pass does (mesh_forward.frag), so light passes through its holes.
#if CUTOUT
#include "surface_varyings.glsl"
#include "common_math.glsl"
#include "surface_material.glsl"

in Surface {
    SurfaceVaryings v;
} fs_in;

void main() {
    if (surfaceCoverage(fs_in.v.uv, fs_in.v.color) == 0.0) discard;
}
#else
void main() {}
#endif
