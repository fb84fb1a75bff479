// GGX prefiltering of one mip level (split-sum, N = V = R), filtered importance sampling:
// SAMPLE_COUNT Hammersley samples of D(h) (n.h), each read from the source mip whose texel solid
// angle matches the sample's: lod = 0.5 log2(omega_s / omega_p) + bias, omega_s = 1 / (N pdf),
// pdf = D(h) / 4 (for N = V), omega_p = 4 pi / (6 size^2). Colour and coverage are both filtered,
// so premultiplied probe colour stays consistent with its alpha.
#include "common_brdf.glsl"
#include "cubemap_direction.glsl"
in vec2 v_coord;
flat in int v_face;

uniform samplerCube u_source;
uniform float u_roughness;       // perceptual roughness of this level
uniform float u_sourceSize;      // level-0 face size of u_source
uniform float u_sourceLevels;
uniform float u_lodBias;         // added to the footprint's lod

out vec4 fragColor;

vec2 hammersley(uint i, uint n) {
    uint bits = bitfieldReverse(i);
    return vec2(float(i) / float(n), float(bits) * 2.3283064365386963e-10);
}

void main() {
    vec3 N = normalize(cubeDirection(v_face, v_coord));
    float alpha = u_roughness * u_roughness;
    if (alpha <= 0.0) { fragColor = textureLod(u_source, N, 0.0); return; }
    vec3 up = abs(N.y) < 0.999 ? vec3(0.0, 1.0, 0.0) : vec3(1.0, 0.0, 0.0);
    vec3 T = normalize(cross(up, N));
    vec3 B = cross(N, T);
    float omegaP = 4.0 * PI / (6.0 * u_sourceSize * u_sourceSize);
    vec4 sum = vec4(0.0);
    float weight = 0.0;
    for (uint i = 0u; i < uint(SAMPLE_COUNT); ++i) {
        vec2 xi = hammersley(i, uint(SAMPLE_COUNT));
        // GGX sample of h: cos(theta) = sqrt((1 - u) / (1 + (a^2 - 1) u))
        float cosTheta = sqrt((1.0 - xi.y) / (1.0 + (alpha * alpha - 1.0) * xi.y));
        float sinTheta = sqrt(1.0 - cosTheta * cosTheta);
        float phi = 2.0 * PI * xi.x;
        vec3 H = T * (sinTheta * cos(phi)) + B * (sinTheta * sin(phi)) + N * cosTheta;
        vec3 L = 2.0 * dot(N, H) * H - N;
        float NoL = dot(N, L);
        if (NoL <= 0.0) continue;
        float pdf = D_GGX(cosTheta, alpha) * 0.25;
        float omegaS = 1.0 / (float(SAMPLE_COUNT) * pdf + 1e-6);
        float lod = clamp(0.5 * log2(omegaS / omegaP) + u_lodBias, 0.0, u_sourceLevels - 1.0);
        sum += textureLod(u_source, L, lod) * NoL;
        weight += NoL;
    }
    fragColor = sum / max(weight, 1e-6);
}
