// The sky behind everything in frames (alpha 1: the frame is opaque).
#include "common_math.glsl"
#include "scene_sky.glsl"
in vec3 v_direction;
out vec4 fragColor;

void main() {
    fragColor = vec4(skyRadiance(normalize(v_direction), 0.0), 1.0);
}
