// DomeLight radiance into a cube: constant colour, or times its lat-long texture (OpenEXR
// orientation: +Y at the top row, +Z at the centre column; x/(W-1) = 1/2 - lambda/(2 pi),
// y/(H-1) = 1/2 - phi/pi with lambda = atan(d.x, d.z), phi = asin(d.y)).
#include "common_math.glsl"
#include "cubemap_direction.glsl"
in vec2 v_coord;
flat in int v_face;

uniform vec3 u_skyColor;
uniform bool u_hasTexture;
uniform sampler2D u_latlong;
uniform vec2 u_latlongSize;
uniform mat3 u_worldToDome;

out vec4 fragColor;

void main() {
    vec3 d = normalize(u_worldToDome * cubeDirection(v_face, v_coord));
    vec3 radiance = u_skyColor;
    if (u_hasTexture) {
        float lambda = atan(d.x, d.z);
        float phi = asin(clamp(d.y, -1.0, 1.0));
        vec2 pixel = vec2((0.5 - lambda / (2.0 * PI)) * (u_latlongSize.x - 1.0),
                          (0.5 - phi / PI) * (u_latlongSize.y - 1.0));
        radiance *= texture(u_latlong, (pixel + 0.5) / u_latlongSize).rgb;
    }
    fragColor = vec4(radiance, 1.0);
}
