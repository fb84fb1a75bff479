// GGX prefiltering of one mip level (split-sum, N = V = R), filtered importance sampling. The
// samples are the same for every texel of a level, so Python tabulates them once per level
// (renderer/capture/prefilter.py `sample_table`): u_samples[i] = (L in the tangent frame of N, whose
// z is n.l, and the source lod of the sample's footprint); here each is turned about N and read.
// Colour and coverage are both filtered, so premultiplied probe colour stays consistent with its alpha.
#include "cubemap_direction.glsl"
in vec2 v_coord;
flat in int v_face;

uniform samplerCube u_source;
uniform vec4 u_samples[SAMPLE_COUNT];
uniform int u_sampleCount;       // samples of this level (those with n.l > 0), <= SAMPLE_COUNT
uniform float u_weight;          // 1 / sum of their n.l

out vec4 fragColor;

void main() {
    vec3 N = normalize(cubeDirection(v_face, v_coord));
    vec3 up = abs(N.y) < 0.999 ? vec3(0.0, 1.0, 0.0) : vec3(1.0, 0.0, 0.0);
    vec3 T = normalize(cross(up, N));
    vec3 B = cross(N, T);
    vec4 sum = vec4(0.0);
    for (int i = 0; i < u_sampleCount; ++i) {
        vec4 s = u_samples[i];
        sum += textureLod(u_source, T * s.x + B * s.y + N * s.z, s.w) * s.z;
    }
    fragColor = sum * u_weight;
}
