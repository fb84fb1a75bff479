// Object -> world for every mesh pass. Capture strategies differ only in where the face's
// view-projection is applied, always as clip = faceViewProj[face] * world, so all three produce
// the same clip coordinates and therefore the same pixels.
//   CAPTURE_TARGET_FRAME: frame or six-pass capture (u_viewProj of the frame or the current face)
//   CAPTURE_TARGET_GS: geometry-shader capture (the GS projects and picks gl_Layer)
//   CAPTURE_TARGET_INSTANCED: instanced capture (instance k draws into the k-th face of the run's
//                      mask, gl_Layer from here), and the geometry-shader capture's runs that
//                      reach one face
// Every draw reads its object -> world matrix and normal matrix from the instance rows
// (renderer/shading/instances.py), one row per drawn instance: a frame, six-pass capture or shadow
// map draws rows baseInstance + gl_InstanceID (an instanced draw of one prototype) as per-instance
// vertex attributes (divisor 1: llvmpipe's vertex fetch reads them; reading a storage-buffer row
// per vertex made the stress scene's shadow maps 1.3-1.45x slower); in layered captures each
// indirect command's baseInstance holds its run's face mask in its low CUBE_FACES bits (bit f:
// face f) and the row above them, read from the storage buffer.
// With SHADE_PER_VERTEX (captures of draws whose triangles cover a few texels:
// renderer/culling/shading_rate.py) the surface is shaded here, once per vertex, instead of once
// per fragment.
#include "surface_varyings.glsl"
#if SHADE_PER_VERTEX
#include "surface_shading.glsl"
#endif

in vec3 in_position;
in vec3 in_normal;
in vec2 in_uv;
in vec3 in_color;
#if NORMAL_MAPPED
in vec4 in_tangent;     // object space; w: the bitangent's sign, B = w cross(N, T)
#endif

#if CAPTURE_TARGET == CAPTURE_TARGET_FRAME
in mat4 in_model;         // object -> world
in mat3 in_normalMatrix;  // (M^-1)^T
#else
struct Instance {
    mat4 model;         // object -> world
    mat4 normalMatrix;  // (M^-1)^T in its upper 3 x 3
};
layout(std430, binding = INSTANCE_BINDING) readonly buffer Instances {
    Instance instances[];
};
#endif

invariant gl_Position;  // the same clip position in every program drawing these vertices (the frame's depth pre-pass)

out Surface {
    SurfaceVaryings v;
} vs_out;

#if CAPTURE_TARGET == CAPTURE_TARGET_FRAME
uniform mat4 u_viewProj;
#elif CAPTURE_TARGET == CAPTURE_TARGET_GS
flat out int faceMask;
#else
uniform mat4 u_faceViewProj[CUBE_FACES];

int nthFace(int mask, int n) {  // the face of the n-th set bit (from 0) of mask
    for (int k = 0; k < n; ++k) mask &= mask - 1;
    return findLSB(mask);
}
#endif

void main() {
#if CAPTURE_TARGET == CAPTURE_TARGET_FRAME
    mat4 model = in_model;
    mat3 normalMatrix = in_normalMatrix;
#else
    Instance instance = instances[gl_BaseInstanceARB >> CUBE_FACES];
    int mask = gl_BaseInstanceARB & ((1 << CUBE_FACES) - 1);
    mat4 model = instance.model;
    mat3 normalMatrix = mat3(instance.normalMatrix);
#endif
    vec4 world = model * vec4(in_position, 1.0);
#if NORMAL_MAPPED
    // tangents carry as directions (M T); a mirroring M flips cross(N, T) against M B, so w takes det's sign
    vec4 tangent = vec4(mat3(model) * in_tangent.xyz, in_tangent.w * sign(determinant(mat3(model))));
#endif
#if SHADE_PER_VERTEX
    vec3 N = normalize(normalMatrix * in_normal);
#if NORMAL_MAPPED
    N = mappedNormal(N, tangent, in_uv);
#endif
    vs_out.v.shaded = shadeSurface(world.xyz, N, in_uv, in_color).rgb;
#else
#if NORMAL_MAPPED
    vs_out.v.tangent = tangent;
#endif
    vs_out.v.worldPos = world.xyz;
    vs_out.v.normal = normalMatrix * in_normal;
    vs_out.v.uv = in_uv;
    vs_out.v.color = in_color;
#endif
#if CAPTURE_TARGET == CAPTURE_TARGET_FRAME
    gl_Position = u_viewProj * world;
#elif CAPTURE_TARGET == CAPTURE_TARGET_GS
    gl_Position = world;
    faceMask = mask;
#else
    int face = nthFace(mask, gl_InstanceID);
    gl_Position = u_faceViewProj[face] * world;
    gl_Layer = face;
#endif
}
