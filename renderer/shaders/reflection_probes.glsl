// Environment reflection, one dispatch over the reflection modes (REFLECTION_MODE, one of
// renderer/gl/constants.py ReflectionMode, defined in every program with MAX_DRAW_PROBES):
//   REFLECTION_NONE, REFLECTION_SKY (sky sampled with R), REFLECTION_PROBES (probe cubes sampled
//   with R), REFLECTION_PARALLAX (probe cubes sampled with the box-projected R' = hit - capture position).
// Probe cubes hold premultiplied colour and coverage a; the sky shows only where a probe saw
// nothing: reflection = sky(R) (1 - a) + probe(R').rgb.
// Probe weights (SPEC §2): falloff 1 inside the influence box, 0 at its faces over blendDistance;
// probes arrive sorted by priority (highest first); each priority group takes what is left,
// shared in proportion when it over-fills; the remainder 1 - sum goes to the sky.

// PROBE_COUNT (0 to MAX_DRAW_PROBES), the probes shading this draw, is compiled in (one program
// variant per count): every probe loop unrolls with constant indices (llvmpipe pays more for a
// loop with a uniform bound, or a sampler picked at run time, than for the probe it samples).
uniform bool u_probeSpecular;   // reflective gprims reflect the probes; others only the sky's share
uniform samplerCube u_probeCube[MAX_DRAW_PROBES];
uniform float u_probeLevels[MAX_DRAW_PROBES];
uniform mat4 u_probeWorldToLocal[MAX_DRAW_PROBES];
uniform mat4 u_probeLocalToWorld[MAX_DRAW_PROBES];
uniform vec3 u_probePosition[MAX_DRAW_PROBES];      // capture position, world
uniform int u_probeHasBox[MAX_DRAW_PROBES];
uniform vec3 u_probeBoxMin[MAX_DRAW_PROBES];         // proxy box, probe-local
uniform vec3 u_probeBoxMax[MAX_DRAW_PROBES];
uniform int u_probeHasInfluence[MAX_DRAW_PROBES];
uniform vec3 u_probeInfluenceMin[MAX_DRAW_PROBES];   // influence box, probe-local
uniform vec3 u_probeInfluenceMax[MAX_DRAW_PROBES];
uniform float u_probeBlend[MAX_DRAW_PROBES];
uniform int u_probePriority[MAX_DRAW_PROBES];
uniform vec3 u_probeSH[MAX_DRAW_PROBES * SH_COEFFICIENTS];
uniform vec3 u_probeDebugColor[MAX_DRAW_PROBES];      // debug views: one colour per probe

float probeFalloff(int i, vec3 P) {
    if (u_probeHasInfluence[i] == 0) return 1.0;
    vec3 p = (u_probeWorldToLocal[i] * vec4(P, 1.0)).xyz;
    vec3 inside = min(p - u_probeInfluenceMin[i], u_probeInfluenceMax[i] - p);
    float d = min(inside.x, min(inside.y, inside.z));
    if (d < 0.0) return 0.0;
    return u_probeBlend[i] > 0.0 ? saturate(d / u_probeBlend[i]) : 1.0;
}

// weights[i] per SPEC §2's priority rule; returns the sky's remainder. Probes arrive sorted by
// priority, so a group is a run of equal priorities; each group is scaled when its first probe
// comes, from what the groups before it left.
float probeWeights(vec3 P, out float weights[MAX_DRAW_PROBES]) {
    for (int k = 0; k < MAX_DRAW_PROBES; ++k) weights[k] = 0.0;
    for (int i = 0; i < PROBE_COUNT; ++i) weights[i] = probeFalloff(i, P);
    float remaining = 1.0;
    float scale = 1.0;
    for (int i = 0; i < PROBE_COUNT; ++i) {
        if (i == 0 || u_probePriority[i] != u_probePriority[max(i - 1, 0)]) {
            float sum = 0.0;
            for (int k = i; k < PROBE_COUNT; ++k) {
                if (u_probePriority[k] == u_probePriority[i]) sum += weights[k];
            }
            scale = sum > remaining ? remaining / sum : 1.0;
            remaining -= sum * scale;
        }
        weights[i] *= scale;
    }
    return max(remaining, 0.0);
}

// Ray P + t R, P inside the proxy box, against the box in probe-local space; R' in world space.
// Outside the box (or without one) the plain R is used.
vec3 boxProjectedDirection(int i, vec3 P, vec3 R) {
    if (u_probeHasBox[i] == 0) return R;
    vec3 p = (u_probeWorldToLocal[i] * vec4(P, 1.0)).xyz;
    if (any(lessThan(p, u_probeBoxMin[i])) || any(greaterThan(p, u_probeBoxMax[i]))) return R;
    vec3 r = mat3(u_probeWorldToLocal[i]) * R;
    vec3 tFar = max((u_probeBoxMax[i] - p) / r, (u_probeBoxMin[i] - p) / r);
    float t = min(tFar.x, min(tFar.y, tFar.z));
    vec3 hitWorld = (u_probeLocalToWorld[i] * vec4(p + t * r, 1.0)).xyz;
    return hitWorld - u_probePosition[i];
}

// The direction probe i is read along: R' in `parallax`, R itself in `probes`.
vec3 probeLookupDirection(int i, vec3 P, vec3 R) {
#if REFLECTION_MODE == REFLECTION_PARALLAX
    return boxProjectedDirection(i, P, R);
#else
    return R;
#endif
}

vec4 sampleProbe(int i, vec3 dir, float roughness) {
    float lod = roughness * (u_probeLevels[i] - 1.0);
    return textureLod(u_probeCube[i], dir, lod);  // i: a constant once the probe loops unroll
}

vec3 evaluateReflection(vec3 P, vec3 R, float roughness) {
#if REFLECTION_MODE == REFLECTION_NONE
    return vec3(0.0);
#else
    vec3 sky = skyRadiance(R, roughness);
#if REFLECTION_MODE == REFLECTION_SKY
    return sky;
#else
    float weights[MAX_DRAW_PROBES];
    float skyWeight = probeWeights(P, weights);
    vec3 result = sky * skyWeight;
    if (!u_probeSpecular) return result;
    for (int i = 0; i < PROBE_COUNT; ++i) {
        vec3 dir = probeLookupDirection(i, P, R);
        vec4 probe = sampleProbe(i, dir, roughness);
        if (weights[i] > 0.0) result += weights[i] * (probe.rgb + sky * (1.0 - probe.a));
    }
    return result;
#endif
#endif
}

// Diffuse irradiance: the probes' SH9 (lighting lights+probes) weighted as above, sky SH for the rest.
vec3 evaluateIrradiance(vec3 P, vec3 N) {
    vec3 skyE = shIrradiance(u_skySH, N);
#if LIGHTING_MODE == LIGHTING_LIGHTS_PROBES && REFLECTION_MODE >= REFLECTION_PROBES
    float weights[MAX_DRAW_PROBES];
    float skyWeight = probeWeights(P, weights);
    vec3 E = skyE * skyWeight;
    for (int i = 0; i < PROBE_COUNT; ++i) {
        vec3 sh[SH_COEFFICIENTS];
        for (int k = 0; k < 9; ++k) sh[k] = u_probeSH[i * 9 + k];
        if (weights[i] > 0.0) E += weights[i] * shIrradiance(sh, N);
    }
    return E;
#else
    return skyE;
#endif
}

// Debug view DEBUG_VIEW_WEIGHTS: each probe's weight painted in its colour, the sky's share in grey.
vec3 debugProbeWeights(vec3 P) {
    float weights[MAX_DRAW_PROBES];
    float skyWeight = probeWeights(P, weights);
    vec3 color = vec3(0.15) * skyWeight;
    for (int i = 0; i < PROBE_COUNT; ++i) color += weights[i] * u_probeDebugColor[i];
    return color;
}

// Debug view DEBUG_VIEW_COVERAGE: the weighted coverage a that the reflection along R' sees;
// white where a probe saw geometry, black where the sky shows through.
vec3 debugProbeCoverage(vec3 P, vec3 R) {
    float weights[MAX_DRAW_PROBES];
    probeWeights(P, weights);
    float coverage = 0.0;
    for (int i = 0; i < PROBE_COUNT; ++i) {
        vec3 dir = probeLookupDirection(i, P, R);
        coverage += weights[i] * sampleProbe(i, dir, 0.0).a;
    }
    return vec3(coverage);
}
