// The shaded colour of a surface point: UsdPreviewSurface under the direct lights, the sky's (or
// the probes') irradiance and the reflection mode's environment. Evaluated per fragment, or per
// vertex in captures of draws whose triangles cover a few texels (SHADE_PER_VERTEX,
// renderer/culling/shading_rate.py); both run this one function.
#include "common_brdf.glsl"
#include "surface_material.glsl"
#include "scene_lights.glsl"
#include "scene_sky.glsl"
#include "reflection_probes.glsl"

uniform vec3 u_eye;                  // camera or capture position, world
uniform float u_reflectionAmount;    // < 0: Fresnel weight; otherwise reflection:amount

// Premultiplied linear radiance and coverage (opacity) at world point P with unit normal N
// facing the side being shaded.
vec4 shadeSurface(vec3 P, vec3 N, vec2 uv, vec3 vertexColor) {
    SurfaceMaterial m = evaluateMaterial(uv, vertexColor);
    vec3 V = normalize(u_eye - P);
    float NoV = max(dot(N, V), 1e-4);
    vec3 R = reflect(-V, N);

    vec3 specularWeight = envBRDF(m.F0, m.roughness, NoV);
    vec3 albedo = m.albedo;
    if (u_reflectionAmount >= 0.0) {
        specularWeight = vec3(u_reflectionAmount);
        albedo *= 1.0 - u_reflectionAmount;
    }
    vec3 lit = m.emissive + directLighting(m, N, V, P);
    // occlusion scales the indirect light (the sky's or the probes'), diffuse and specular alike,
    // and no direct light
    vec3 diffuseIndirect = albedo * INV_PI * (m.occlusion * evaluateIrradiance(P, N));
    vec3 specularIndirect = specularWeight * (m.occlusion * evaluateReflection(P, R, m.roughness));
#if CLEARCOAT
    // the clear layer reflects c (F0 A + B) of the environment at its own roughness (split sum)
    // and passes 1 - c Fc of the indirect light to the base, as it does the direct (brdfTerm)
    float passed = 1.0 - m.clearcoat * F_Schlick(vec3(CLEARCOAT_F0), NoV).x;
    vec3 coat = m.clearcoat * envBRDF(vec3(CLEARCOAT_F0), m.clearcoatRoughness, NoV)
              * (m.occlusion * evaluateReflection(P, R, m.clearcoatRoughness));
    diffuseIndirect *= passed;
    specularIndirect = specularIndirect * passed + coat;
#endif
    vec3 color = lit + diffuseIndirect + specularIndirect;
    return vec4(color * m.opacity, m.opacity);
}
