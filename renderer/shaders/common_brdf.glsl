// Metallic-roughness GGX (Trowbridge-Reitz) with Schlick Fresnel and Lambert diffuse.
// Perceptual roughness r; alpha = r^2.
#include "common_math.glsl"

// UsdPreviewSurface's clearcoat, approximated: a clear layer of ior 1.5, F0 = ((1.5 - 1) / (1.5 + 1))^2
const float CLEARCOAT_F0 = 0.04;

// Normal distribution D(h) = a^2 / (pi ((n.h)^2 (a^2 - 1) + 1)^2)
float D_GGX(float NoH, float alpha) {
    float a2 = alpha * alpha;
    float d = NoH * NoH * (a2 - 1.0) + 1.0;
    return a2 / (PI * d * d);
}

// Height-correlated Smith visibility V = G / (4 n.l n.v)
float V_SmithGGX(float NoV, float NoL, float alpha) {
    float a2 = alpha * alpha;
    float gv = NoL * sqrt(NoV * NoV * (1.0 - a2) + a2);
    float gl = NoV * sqrt(NoL * NoL * (1.0 - a2) + a2);
    return 0.5 / max(gv + gl, 1e-6);
}

// Schlick: F = F0 + (F90 - F0)(1 - v.h)^5; F90 = saturate(50 F0) so that F0 = 0 (ior 1) reflects nothing.
vec3 F_Schlick(vec3 F0, float VoH) {
    vec3 F90 = vec3(saturate(50.0 * dot(F0, vec3(0.33))));
    float x = 1.0 - VoH; float x2 = x * x; float f = x2 * x2 * x;
    return F0 + (F90 - F0) * f;
}

// Split-sum environment BRDF: specular weight = F0 * A + F90 * B with (A, B) from a table
// integrated once on the CPU (renderer/shading/brdf_lut.py), x = n.v, y = perceptual roughness.
uniform sampler2D u_brdfLut;

vec3 envBRDF(vec3 F0, float roughness, float NoV) {
    const float size = 32.0;  // LUT_SIZE: cell centres at (k + 0.5) / size
    vec2 uv = (vec2(NoV, roughness) * (size - 1.0) + 0.5) / size;
    vec2 AB = texture(u_brdfLut, uv).rg;
    float F90 = saturate(50.0 * dot(F0, vec3(0.33)));
    return F0 * AB.x + F90 * AB.y;
}

// Real SH9 irradiance (Ramamoorthi-Hanrahan): E(n) = sum_l A_l sum_m L_lm Y_lm(n),
// A0 = pi, A1 = 2pi/3, A2 = pi/4; coefficients ordered l = 0..2, m = -l..l, no Condon-Shortley phase.
vec3 shIrradiance(vec3 sh[SH_COEFFICIENTS], vec3 n) {
    const float A0 = PI, A1 = 2.0 * PI / 3.0, A2 = PI / 4.0;
    return A0 * 0.282095 * sh[0]
         + A1 * 0.488603 * (n.y * sh[1] + n.z * sh[2] + n.x * sh[3])
         + A2 * (1.092548 * n.x * n.y * sh[4] + 1.092548 * n.y * n.z * sh[5]
                 + 0.315392 * (3.0 * n.z * n.z - 1.0) * sh[6]
                 + 1.092548 * n.x * n.z * sh[7] + 0.546274 * (n.x * n.x - n.y * n.y) * sh[8]);
}
