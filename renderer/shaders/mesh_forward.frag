// Forward shading of UsdPreviewSurface for frames and probe captures. Output is premultiplied
// linear radiance with coverage in alpha: opaque geometry writes a = 1.
#include "surface_varyings.glsl"

in Surface {
    SurfaceVaryings v;
} fs_in;

out vec4 fragColor;

#if SHADE_PER_VERTEX
#include "common_math.glsl"
#include "surface_material.glsl"

void main() {
    // coverage from the material, not interpolated: opaque geometry writes exactly 1
    fragColor = vec4(fs_in.v.shaded, coverage(u_opacity));
    if (fragColor.a == 0.0 && u_opacityThreshold > 0.0) discard;
}
#else
#include "surface_shading.glsl"

void main() {
    vec3 N = normalize(fs_in.v.normal);
    if (!gl_FrontFacing) N = -N;
#if NORMAL_MAPPED
    N = mappedNormal(N, fs_in.v.tangent, fs_in.v.uv);
#endif
    vec3 P = fs_in.v.worldPos;
    fragColor = shadeSurface(P, N, fs_in.v.uv, fs_in.v.color);
    if (fragColor.a == 0.0 && u_opacityThreshold > 0.0) discard;  // a cutout's uncovered texel
#if DEBUG_VIEW == DEBUG_VIEW_WEIGHTS
    fragColor = vec4(debugProbeWeights(P), 1.0);
#elif DEBUG_VIEW == DEBUG_VIEW_COVERAGE
    fragColor = vec4(debugProbeCoverage(P, reflect(normalize(P - u_eye), N)), 1.0);
#endif
}
#endif
