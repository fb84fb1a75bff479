// The buffers of a skinned mesh (renderer/gpu_skinning.py, renderer/scene/types.py SkinBinding and
// SkinPose): uploaded once, but for the pose (joints, shapeWeights), written each frame.
layout(local_size_x = SKIN_GROUP_SIZE) in;

struct Joint {
    mat4 point;   // geomBindTransform · skinning transform, for column vectors
    mat4 normal;  // its upper 3 x 3 inverse transposed, in the upper 3 x 3
};

layout(std430, binding = SKIN_INFLUENCES) readonly buffer Influences { vec2 influences[]; };  // joint, weight
layout(std430, binding = SKIN_JOINTS) readonly buffer Joints { Joint joints[]; };
layout(std430, binding = SKIN_SKINNED_POINTS) buffer SkinnedPoints { vec4 skinnedPoints[]; };

uniform int u_count;       // invocations that do work: points or vertices
uniform int u_influences;  // K, influences per point
uniform mat4 u_skelToMesh;  // S
