// Forward shading of UsdPreviewSurface for frames and probe captures. Output is premultiplied
// linear radiance with coverage in alpha: opaque geometry writes a = 1.
#include "common_brdf.glsl"
#include "surface_material.glsl"
#include "scene_lights.glsl"
#include "scene_sky.glsl"
#include "reflection_probes.glsl"

in Surface {
    vec3 worldPos;
    vec3 normal;
    vec2 uv;
    vec3 color;
} fs_in;

uniform vec3 u_eye;                  // camera or capture position, world
uniform float u_reflectionAmount;    // < 0: Fresnel weight; otherwise reflection:amount

out vec4 fragColor;

void main() {
    SurfaceMaterial m = evaluateMaterial(fs_in.uv, fs_in.color);
    vec3 N = normalize(fs_in.normal);
    if (!gl_FrontFacing) N = -N;
    vec3 P = fs_in.worldPos;
    vec3 V = normalize(u_eye - P);
    float NoV = max(dot(N, V), 1e-4);
    vec3 R = reflect(-V, N);

    vec3 specularWeight = envBRDF(m.F0, m.roughness, NoV);
    vec3 albedo = m.albedo;
    if (u_reflectionAmount >= 0.0) {
        specularWeight = vec3(u_reflectionAmount);
        albedo *= 1.0 - u_reflectionAmount;
    }
    vec3 color = m.emissive + directLighting(m, N, V, P);
    color += albedo * INV_PI * evaluateIrradiance(P, N);
    color += specularWeight * evaluateReflection(P, R, m.roughness);
    fragColor = vec4(color * m.opacity, m.opacity);
#if DEBUG_VIEW == 1
    fragColor = vec4(debugProbeWeights(P), 1.0);
#elif DEBUG_VIEW == 2
    fragColor = vec4(debugProbeCoverage(P, R), 1.0);
#endif
}
