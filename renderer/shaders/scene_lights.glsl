// Direct lighting from DistantLight, SphereLight and RectLight.
//   distant: irradiance E = radiance (on a surface facing it)
//   sphere:  E = pi L (r / d)^2, exact for a sphere wholly above the horizon; specular uses a
//            widened lobe alpha' = saturate(alpha + r / (2 d)) (Karis' sphere normalisation)
//   rect:    a one-sided Lambertian emitter approximated at its centre:
//            E = L w h max(0, cos_emitter) / d^2, emitting along u_lightDir
// Lights arrive grouped by type (renderer/shading/lights.py pack_lights), shadowed lights first
// in their group: LIGHTS_DISTANT distant lights from index 0, then LIGHTS_SPHERE sphere lights,
// then LIGHTS_RECT rect lights. The counts are compiled in (one program variant per layout), so
// every loop unrolls with constant indices and a type the scene lacks costs nothing: llvmpipe runs
// both sides of a branch under a mask, and a loop with a uniform bound there cost more than the
// light it shades (measured).
// The first DISTANT_SHADOWS (0 or 1) distant lights cast a shadow through u_shadowMap (bilinear
// 2 x 2 PCF); the first POINT_SHADOWS sphere lights through the shadow cubes u_pointShadow[k].
// MAX_LIGHTS and MAX_POINT_SHADOWS are defined in every program (renderer/gl/constants.py).
#define SPHERE_LIGHTS_BEGIN LIGHTS_DISTANT
#define RECT_LIGHTS_BEGIN (LIGHTS_DISTANT + LIGHTS_SPHERE)

uniform vec3 u_lightPos[MAX_LIGHTS];
uniform vec3 u_lightDir[MAX_LIGHTS];       // the way light travels
uniform vec3 u_lightRadiance[MAX_LIGHTS];
uniform vec3 u_lightSize[MAX_LIGHTS];      // sphere: (r, -, -), rect: (w, h, -)
uniform vec2 u_lightResponse[MAX_LIGHTS];  // UsdLux inputs:diffuse, inputs:specular multipliers
uniform sampler2DShadow u_shadowMap;
uniform mat4 u_shadowViewProj;
uniform float u_shadowTexelWorld;          // one shadow texel in world units
// How far (world units) the drawn surface may lie inside the one the shadows were cast from: a
// round gprim drawn at a coarser level of detail in a capture (renderer/culling/lod.py), 0
// otherwise. Shadow lookups start that much further out along N.
uniform float u_shadowInset;

// SphereLight shadow cubes (renderer/passes/point_shadow.py), slot k for sphere light k
// (units set with glProgramUniform1iv: renderer/gl/uniforms.py set_sampler_units)
uniform samplerCubeShadow u_pointShadow[MAX_POINT_SHADOWS];
uniform vec3 u_pointShadowRange[MAX_POINT_SHADOWS];    // near, far, one texel at unit distance

// Four bilinear comparison taps 1.5 texels apart across the direction to the light (a soft
// 4 x 4 texel footprint), each against the depth its own direction stores.
float pointShadow(int slot, vec3 P, vec3 N, vec3 lightPos) {
    vec3 range = u_pointShadowRange[slot];
    vec3 d = P - lightPos;
    float texel = range.z * length(d);               // one texel at this distance
    d += N * (texel + u_shadowInset);                // normal offset against acne
    vec3 up = abs(d.y) < 0.99 * length(d) ? vec3(0.0, 1.0, 0.0) : vec3(1.0, 0.0, 0.0);
    vec3 t = normalize(cross(up, d)) * (0.75 * texel);
    vec3 b = normalize(cross(d, t)) * (0.75 * texel);
    float n = range.x, f = range.y;
    float lit = 0.0;
    for (int k = 0; k < 4; ++k) {
        vec3 tap = d + ((k & 1) == 0 ? -t : t) + ((k & 2) == 0 ? -b : b);
        float z = max(abs(tap.x), max(abs(tap.y), abs(tap.z)));
        float depth = ((f + n) / (f - n) - 2.0 * f * n / ((f - n) * z)) * 0.5 + 0.5;
        lit += texture(u_pointShadow[slot], vec4(tap, depth - 2e-4));
    }
    return 0.25 * lit;
}

float distantShadow(vec3 P, vec3 N, vec3 L) {
    // normal offset against acne: half a shadow texel in world units along N
    vec4 clip = u_shadowViewProj * vec4(P + N * (u_shadowTexelWorld + u_shadowInset), 1.0);
    vec3 ndc = clip.xyz / clip.w * 0.5 + 0.5;
    if (any(lessThan(ndc, vec3(0.0))) || any(greaterThan(ndc, vec3(1.0)))) return 1.0;
    // one bilinear comparison tap: 2 x 2 texel PCF
    return texture(u_shadowMap, vec3(ndc.xy, ndc.z - 0.0015));
}

// GGX alpha of a perceptual roughness, widened by `widen` for a sphere light (0 for the others).
float lobeAlpha(float roughness, float widen) {
    return saturate(max(roughness * roughness, 0.002) + widen);
}

vec3 brdfTerm(SurfaceMaterial m, vec3 N, vec3 V, vec3 L, float widen, vec2 response) {
    vec3 H = normalize(V + L);
    float NoL = saturate(dot(N, L));
    float NoV = max(dot(N, V), 1e-4);
    float NoH = saturate(dot(N, H));
    float VoH = saturate(dot(V, H));
    float alpha = lobeAlpha(m.roughness, widen);
    vec3 F = F_Schlick(m.F0, VoH);
    vec3 specular = F * (D_GGX(NoH, alpha) * V_SmithGGX(NoV, NoL, alpha));
    vec3 base = response.x * m.albedo * INV_PI + response.y * specular;
#if CLEARCOAT
    // a second GGX lobe of F0 CLEARCOAT_F0 and the clearcoat roughness over the base, which
    // passes 1 - c Fc of the light (Fc the layer's Schlick Fresnel, c its weight)
    float coatAlpha = lobeAlpha(m.clearcoatRoughness, widen);
    float Fc = m.clearcoat * F_Schlick(vec3(CLEARCOAT_F0), VoH).x;
    base = base * (1.0 - Fc) + response.y * Fc * (D_GGX(NoH, coatAlpha) * V_SmithGGX(NoV, NoL, coatAlpha));
#endif
    return base;
}

vec3 directLighting(SurfaceMaterial m, vec3 N, vec3 V, vec3 P) {
    // no `continue` in these loops: with it the compiler keeps them as loops instead of unrolling
    vec3 total = vec3(0.0);
    for (int i = 0; i < LIGHTS_DISTANT; ++i) {
        vec3 L = -u_lightDir[i];
        float NoL = dot(N, L);
        if (NoL > 0.0) {
            vec3 E = u_lightRadiance[i];
            if (i < DISTANT_SHADOWS) E *= distantShadow(P, N, L);
            total += brdfTerm(m, N, V, L, 0.0, u_lightResponse[i]) * E * NoL;
        }
    }
    for (int i = SPHERE_LIGHTS_BEGIN; i < RECT_LIGHTS_BEGIN; ++i) {
        vec3 toLight = u_lightPos[i] - P;
        float d2 = max(dot(toLight, toLight), 1e-8);
        float d = sqrt(d2);
        vec3 L = toLight / d;
        float NoL = dot(N, L);
        if (NoL > 0.0) {
            float r = u_lightSize[i].x;
            vec3 E = u_lightRadiance[i] * PI * min(r * r / d2, 1.0);
            int slot = i - SPHERE_LIGHTS_BEGIN;
            if (slot < POINT_SHADOWS) E *= pointShadow(slot, P, N, u_lightPos[i]);
            total += brdfTerm(m, N, V, L, r / (2.0 * d), u_lightResponse[i]) * E * NoL;
        }
    }
    for (int i = RECT_LIGHTS_BEGIN; i < RECT_LIGHTS_BEGIN + LIGHTS_RECT; ++i) {
        vec3 toLight = u_lightPos[i] - P;
        float d2 = max(dot(toLight, toLight), 1e-8);
        vec3 L = toLight / sqrt(d2);
        float NoL = dot(N, L);
        if (NoL > 0.0) {
            float cosEmitter = max(dot(u_lightDir[i], -L), 0.0);
            vec3 E = u_lightRadiance[i] * (u_lightSize[i].x * u_lightSize[i].y * cosEmitter / d2);
            total += brdfTerm(m, N, V, L, 0.0, u_lightResponse[i]) * E * NoL;
        }
    }
    return total;
}
