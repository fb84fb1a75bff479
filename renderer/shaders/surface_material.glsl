// UsdPreviewSurface inputs: constants, optionally replaced by textures (value = tex * scale + bias).
struct SurfaceMaterial {
    vec3 diffuse;
    vec3 emissive;
    float metallic;
    float roughness;
    float opacity;
    vec3 F0;            // normal-incidence reflectance
    vec3 albedo;        // Lambert albedo after the metallic split
    float occlusion;    // scales the indirect light (sky, probes) only
    float clearcoat;    // weight of the clear layer (CLEARCOAT variants; 0 otherwise)
    float clearcoatRoughness;
};

// A clearcoat layer (UsdPreviewSurface clearcoat > 0 or textured) is compiled in only where a
// material has one (renderer/shading/programs.py material_variant).
#ifndef CLEARCOAT
#define CLEARCOAT 0
#endif

uniform vec3 u_diffuse;
uniform vec3 u_emissive;
uniform float u_metallic;
uniform float u_roughness;
uniform float u_opacity;
uniform float u_opacityThreshold;   // > 0: a cutout (UsdPreviewSurface opacityThreshold)
uniform float u_ior;
uniform vec3 u_specularColor;
uniform bool u_useSpecularWorkflow;
uniform float u_occlusion;
uniform float u_clearcoat;
uniform float u_clearcoatRoughness;
uniform int u_vertexInput;          // the slot (SLOT_*) the per-vertex primvar feeds: displayColor
                                    // with no material, or a primvar reader's; -1: none

// Texture slots compiled in: bit k of MATERIAL_TEXTURES set when slot k is bound (one program
// variant per set of bound slots, renderer/shading/programs.py ForwardPass), so an unbound slot
// costs no texture fetch even where both sides of a branch run under a mask.
// SLOT_DIFFUSE_COLOR, SLOT_EMISSIVE_COLOR, SLOT_METALLIC, SLOT_ROUGHNESS, SLOT_OPACITY, SLOT_NORMAL,
// SLOT_OCCLUSION, SLOT_CLEARCOAT, SLOT_CLEARCOAT_ROUGHNESS, SLOT_SPECULAR_COLOR (TEXTURE_SLOTS)
uniform sampler2D u_texDiffuse;
uniform sampler2D u_texEmissive;
uniform sampler2D u_texMetallic;
uniform sampler2D u_texRoughness;
uniform sampler2D u_texOpacity;
uniform sampler2D u_texNormal;
uniform sampler2D u_texOcclusion;
uniform sampler2D u_texClearcoat;
uniform sampler2D u_texClearcoatRoughness;
uniform sampler2D u_texSpecularColor;
uniform vec4 u_texScale[TEXTURE_SLOT_COUNT];
uniform vec4 u_texBias[TEXTURE_SLOT_COUNT];
uniform int u_texChannel[TEXTURE_SLOT_COUNT];        // CHANNEL_RGB, CHANNEL_R … CHANNEL_A
uniform ivec2 u_texWrap[TEXTURE_SLOT_COUNT];         // wrapS, wrapT: WRAP_REPEAT … WRAP_BLACK
// UsdTransform2d on st as the rows of a 2 x 3 affine map: s' = dot(S, (s, t, 1)), t' = dot(T, (s, t, 1))
uniform vec3 u_texTransformS[TEXTURE_SLOT_COUNT];
uniform vec3 u_texTransformT[TEXTURE_SLOT_COUNT];

// st under a wrap mode: mirror folds it, 1 - |mod(x, 2) - 1|; repeat and clamp are the sampler's.
vec2 wrapST(vec2 st, ivec2 wrap) {
    vec2 folded = 1.0 - abs(mod(st, 2.0) - 1.0);
    return vec2(wrap.x == WRAP_MIRROR ? folded.x : st.x, wrap.y == WRAP_MIRROR ? folded.y : st.y);
}

vec4 sampleSlot(sampler2D tex, int slot, vec2 uv) {
    ivec2 wrap = u_texWrap[slot];
    vec3 st1 = vec3(uv, 1.0);
    vec2 st = wrapST(vec2(dot(u_texTransformS[slot], st1), dot(u_texTransformT[slot], st1)), wrap);
    // black: texel (0, 0, 0, 0) outside [0, 1]
    bvec2 outside = bvec2(st.x < 0.0 || st.x > 1.0, st.y < 0.0 || st.y > 1.0);
    bool black = (wrap.x == WRAP_BLACK && outside.x) || (wrap.y == WRAP_BLACK && outside.y);
    // USD's st has v up; GL textures have row 0 at t = 0, and images are uploaded top row first.
    vec4 texel = black ? vec4(0.0) : texture(tex, vec2(st.x, 1.0 - st.y));
    vec4 value = texel * u_texScale[slot] + u_texBias[slot];
    int channel = u_texChannel[slot];
    if (channel == CHANNEL_RGB) return value;
    float scalar = channel == CHANNEL_R ? value.r : channel == CHANNEL_G ? value.g : channel == CHANNEL_B ? value.b : value.a;
    return vec4(scalar);
}

// Coverage of an opacity: itself, or for a cutout 1 at or above the threshold and 0 below (the
// fragment shader discards 0: no blending, no depth).
float coverage(float opacity) {
    return u_opacityThreshold > 0.0 ? step(u_opacityThreshold, opacity) : saturate(opacity);
}

bool hasTexture(int slot) { return (MATERIAL_TEXTURES & (1 << slot)) != 0; }

// an input's constant, or the vertex primvar where it feeds that slot (scalars read its first component)
vec3 constantOr(int slot, vec3 value, vec3 vertexColor) { return u_vertexInput == slot ? vertexColor : value; }

#if NORMAL_MAPPED
// The tangent-space normal map's normal: normalize(n.x T + n.y B + n.z N) with n = texel * scale + bias
// and B = w cross(N, T), T and N as interpolated (MikkTSpace's per-pixel bitangent); N if T is 0.
vec3 mappedNormal(vec3 N, vec4 tangent, vec2 uv) {
    if (!hasTexture(SLOT_NORMAL) || dot(tangent.xyz, tangent.xyz) < 1e-12) return N;
    vec3 n = sampleSlot(u_texNormal, SLOT_NORMAL, uv).xyz;
    vec3 B = tangent.w * cross(N, tangent.xyz);
    return normalize(n.x * tangent.xyz + n.y * B + n.z * N);
}
#endif

// The coverage of the surface at uv (the shadow depth passes discard a cutout's 0 as frames do).
float surfaceCoverage(vec2 uv, vec3 vertexColor) {
    return coverage(hasTexture(SLOT_OPACITY) ? sampleSlot(u_texOpacity, SLOT_OPACITY, uv).r
                                             : constantOr(SLOT_OPACITY, vec3(u_opacity), vertexColor).r);
}

SurfaceMaterial evaluateMaterial(vec2 uv, vec3 vertexColor) {
    SurfaceMaterial m;
    m.diffuse = constantOr(SLOT_DIFFUSE_COLOR, u_diffuse, vertexColor);
    if (hasTexture(SLOT_DIFFUSE_COLOR)) m.diffuse = sampleSlot(u_texDiffuse, SLOT_DIFFUSE_COLOR, uv).rgb;
    m.emissive = hasTexture(SLOT_EMISSIVE_COLOR) ? sampleSlot(u_texEmissive, SLOT_EMISSIVE_COLOR, uv).rgb
                                                 : constantOr(SLOT_EMISSIVE_COLOR, u_emissive, vertexColor);
    m.metallic = saturate(hasTexture(SLOT_METALLIC) ? sampleSlot(u_texMetallic, SLOT_METALLIC, uv).r
                                                    : constantOr(SLOT_METALLIC, vec3(u_metallic), vertexColor).r);
    m.roughness = saturate(hasTexture(SLOT_ROUGHNESS) ? sampleSlot(u_texRoughness, SLOT_ROUGHNESS, uv).r
                                                      : constantOr(SLOT_ROUGHNESS, vec3(u_roughness), vertexColor).r);
    m.opacity = surfaceCoverage(uv, vertexColor);
    m.occlusion = hasTexture(SLOT_OCCLUSION) ? sampleSlot(u_texOcclusion, SLOT_OCCLUSION, uv).r
                                             : constantOr(SLOT_OCCLUSION, vec3(u_occlusion), vertexColor).r;
    m.clearcoat = 0.0;
    m.clearcoatRoughness = 0.0;
#if CLEARCOAT
    m.clearcoat = saturate(hasTexture(SLOT_CLEARCOAT) ? sampleSlot(u_texClearcoat, SLOT_CLEARCOAT, uv).r
                                                      : constantOr(SLOT_CLEARCOAT, vec3(u_clearcoat), vertexColor).r);
    m.clearcoatRoughness = saturate(hasTexture(SLOT_CLEARCOAT_ROUGHNESS)
        ? sampleSlot(u_texClearcoatRoughness, SLOT_CLEARCOAT_ROUGHNESS, uv).r
        : constantOr(SLOT_CLEARCOAT_ROUGHNESS, vec3(u_clearcoatRoughness), vertexColor).r);
#endif
    if (u_useSpecularWorkflow) {
        m.F0 = hasTexture(SLOT_SPECULAR_COLOR) ? sampleSlot(u_texSpecularColor, SLOT_SPECULAR_COLOR, uv).rgb
                                               : constantOr(SLOT_SPECULAR_COLOR, u_specularColor, vertexColor);
        m.albedo = m.diffuse;
    } else {
        // F0 from ior for dielectrics: ((ior - 1) / (ior + 1))^2 (0.04 at 1.5); metals reflect their colour.
        float f = (u_ior - 1.0) / (u_ior + 1.0);
        m.F0 = mix(vec3(f * f), m.diffuse, m.metallic);
        m.albedo = m.diffuse * (1.0 - m.metallic);
    }
    return m;
}
