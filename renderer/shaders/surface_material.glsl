// UsdPreviewSurface inputs: constants, optionally replaced by textures (value = tex * scale + bias).
struct SurfaceMaterial {
    vec3 diffuse;
    vec3 emissive;
    float metallic;
    float roughness;
    float opacity;
    vec3 F0;            // normal-incidence reflectance
    vec3 albedo;        // Lambert albedo after the metallic split
};

uniform vec3 u_diffuse;
uniform vec3 u_emissive;
uniform float u_metallic;
uniform float u_roughness;
uniform float u_opacity;
uniform float u_opacityThreshold;   // > 0: a cutout (UsdPreviewSurface opacityThreshold)
uniform float u_ior;
uniform vec3 u_specularColor;
uniform bool u_useSpecularWorkflow;
uniform int u_vertexInput;          // the slot (SLOT_*) the per-vertex primvar feeds: displayColor
                                    // with no material, or a primvar reader's; -1: none

// Texture slots compiled in: bit k of MATERIAL_TEXTURES set when slot k is bound (one program
// variant per set of bound slots, renderer/shading/programs.py ForwardPass), so an unbound slot
// costs no texture fetch even where both sides of a branch run under a mask.
// SLOT_DIFFUSE_COLOR, SLOT_EMISSIVE_COLOR, SLOT_METALLIC, SLOT_ROUGHNESS, SLOT_OPACITY (TEXTURE_SLOTS)
uniform sampler2D u_texDiffuse;
uniform sampler2D u_texEmissive;
uniform sampler2D u_texMetallic;
uniform sampler2D u_texRoughness;
uniform sampler2D u_texOpacity;
uniform vec4 u_texScale[TEXTURE_SLOT_COUNT];
uniform vec4 u_texBias[TEXTURE_SLOT_COUNT];
uniform int u_texChannel[TEXTURE_SLOT_COUNT];        // CHANNEL_RGB, CHANNEL_R … CHANNEL_A

vec4 sampleSlot(sampler2D tex, int slot, vec2 uv) {
    // USD's st has v up; GL textures have row 0 at t = 0, and images are uploaded top row first.
    vec4 value = texture(tex, vec2(uv.x, 1.0 - uv.y)) * u_texScale[slot] + u_texBias[slot];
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
    m.opacity = coverage(hasTexture(SLOT_OPACITY) ? sampleSlot(u_texOpacity, SLOT_OPACITY, uv).r
                                                  : constantOr(SLOT_OPACITY, vec3(u_opacity), vertexColor).r);
    if (u_useSpecularWorkflow) {
        m.F0 = u_specularColor;
        m.albedo = m.diffuse;
    } else {
        // F0 from ior for dielectrics: ((ior - 1) / (ior + 1))^2 (0.04 at 1.5); metals reflect their colour.
        float f = (u_ior - 1.0) / (u_ior + 1.0);
        m.F0 = mix(vec3(f * f), m.diffuse, m.metallic);
        m.albedo = m.diffuse * (1.0 - m.metallic);
    }
    return m;
}
