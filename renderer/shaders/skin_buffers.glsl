// The buffers of a skinned mesh (renderer/gpu_skinning.py, renderer/scene/types.py SkinBinding and
// SkinPose): uploaded once, but for the pose (joints, shapeWeights), written each frame.
layout(local_size_x = SKIN_GROUP_SIZE) in;

layout(std430, binding = SKIN_INFLUENCES) readonly buffer Influences { vec2 influences[]; };  // joint, weight

uniform int u_count;       // invocations that do work: points or vertices
uniform int u_influences;  // K, influences per point
uniform mat4 u_skelToMesh;  // S
// The pose's joints in a texture (fetched faster than from a storage buffer on llvmpipe), three
// texels each, the rows of a 3 x 4 matrix for column vectors: row 0 of the texture holds J_k
// (geomBindTransform · skinning transform), row 1 N_k (the inverse transpose of its upper 3 x 3).
uniform sampler2D u_joints;

vec3 jointTimes(int row, int joint, vec4 v) {
    ivec2 at = ivec2(3 * joint, row);
    return vec3(dot(texelFetch(u_joints, at, 0), v), dot(texelFetch(u_joints, at + ivec2(1, 0), 0), v),
                dot(texelFetch(u_joints, at + ivec2(2, 0), 0), v));
}
vec3 jointPoint(int joint, vec3 p) { return jointTimes(0, joint, vec4(p, 1.0)); }
vec3 jointDirection(int joint, vec3 d) { return jointTimes(0, joint, vec4(d, 0.0)); }
vec3 jointNormal(int joint, vec3 n) { return jointTimes(1, joint, vec4(n, 0.0)); }

// The skinned points, an RGBA32F image of SKIN_POINTS_WIDTH texels a row (read as a texture: faster
// gathers than a storage buffer's on llvmpipe)
ivec2 pointTexel(int p) { return ivec2(p % SKIN_POINTS_WIDTH, p / SKIN_POINTS_WIDTH); }
