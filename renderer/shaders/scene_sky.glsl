// The static sky (DomeLight): a cube map of its radiance, GGX-prefiltered down its mips when a
// rough surface needs it (level m for perceptual roughness m / (levels - 1)), and its SH9.
uniform samplerCube u_skyCube;
uniform float u_skyLevels;       // mip levels holding prefiltered radiance (1: level 0 only)
uniform vec3 u_skySH[SH_COEFFICIENTS];

vec3 skyRadiance(vec3 dir, float roughness) {
    return textureLod(u_skyCube, dir, roughness * (u_skyLevels - 1.0)).rgb;
}
