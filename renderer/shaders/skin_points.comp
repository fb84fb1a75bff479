// A skinned mesh's points at this frame's pose, once per frame (renderer/gpu_skinning.py):
// blend shapes, then linear blend skinning in the skeleton's space, then into the mesh's own
// (UsdSkel's formula; SkinPose writes it for row vectors, these are column vectors):
//   b = p + sum_s v_s offset_s,  p_skel = sum_k w_k (J_k [b, 1]),  p_mesh = S [p_skel, 1]
#include "skin_buffers.glsl"

layout(std430, binding = SKIN_REST_POINTS) readonly buffer RestPoints { vec4 restPoints[]; };
layout(std430, binding = SKIN_SHAPE_STARTS) readonly buffer ShapeStarts { int shapeStarts[]; };
layout(std430, binding = SKIN_SHAPE_OFFSETS) readonly buffer ShapeOffsets { vec4 shapeOffsets[]; };  // offset, shape
layout(std430, binding = SKIN_SHAPE_WEIGHTS) readonly buffer ShapeWeights { float shapeWeights[]; };
layout(rgba32f, binding = SKIN_POINTS_IMAGE) writeonly uniform image2D u_skinnedPoints;

void main() {
    int p = int(gl_GlobalInvocationID.x);
    if (p >= u_count) return;
    vec3 blended = restPoints[p].xyz;
    for (int e = shapeStarts[p]; e < shapeStarts[p + 1]; ++e) {
        blended += shapeWeights[int(shapeOffsets[e].w)] * shapeOffsets[e].xyz;
    }
    vec3 skel = vec3(0.0);
    for (int k = 0; k < u_influences; ++k) {
        vec2 influence = influences[p * u_influences + k];
        skel += influence.y * jointPoint(int(influence.x), blended);
    }
    imageStore(u_skinnedPoints, pointTexel(p), u_skelToMesh * vec4(skel, 1.0));
}
