// The vertex buffer of a skinned mesh at this frame's pose, after skin_points.comp: each vertex's
// position is its point's, and its normal
//   AUTHORED_NORMALS: the authored rest normal skinned as UsdSkelSkinNormalsLBS does,
//                     n_skel = sum_k w_k (N_k n), N_k the inverse transpose of J_k, n_mesh = N_S n_skel
//   otherwise:        the area-weighted normal of the skinned triangles around its point,
//                     sum cross(b - a, c - a) (as renderer/scene/mesh.py area_weighted_normals)
// normalised ((0, 1, 0) where it has no length); with TANGENTS (a normal-mapped draw read them) its
// tangent, a direction: t_mesh = S3 sum_k w_k (J3_k t), as mesh_transform.vert carries it by M,
// its bitangent sign kept. Every pass of the frame then draws these vertices.
#include "skin_buffers.glsl"

layout(std430, binding = SKIN_VERTEX_POINTS) readonly buffer VertexPoints { int vertexPoints[]; };
layout(std430, binding = SKIN_VERTICES) buffer Vertices { float vertices[]; };  // VERTEX_FLOATS each
uniform sampler2D u_skinnedPoints;

vec3 skinned(int p) { return texelFetch(u_skinnedPoints, pointTexel(p), 0).xyz; }
#if AUTHORED_NORMALS
layout(std430, binding = SKIN_REST_NORMALS) readonly buffer RestNormals { vec4 restNormals[]; };
uniform mat3 u_meshNormal;  // N_S, the inverse transpose of S
#else
layout(std430, binding = SKIN_POINT_TRIANGLES) readonly buffer PointTriangles { int pointTriangles[]; };
layout(std430, binding = SKIN_ADJACENCY_STARTS) readonly buffer AdjacencyStarts { int adjacencyStarts[]; };
layout(std430, binding = SKIN_ADJACENT) readonly buffer Adjacent { int adjacent[]; };
#endif
#if TANGENTS
layout(std430, binding = SKIN_REST_TANGENTS) readonly buffer RestTangents { vec4 restTangents[]; };
layout(std430, binding = SKIN_TANGENTS) writeonly buffer Tangents { vec4 tangents[]; };
#endif

void main() {
    int v = int(gl_GlobalInvocationID.x);
    if (v >= u_count) return;
    int p = vertexPoints[v];
    vec3 position = skinned(p);
    vec3 normal = vec3(0.0);
#if AUTHORED_NORMALS
    for (int k = 0; k < u_influences; ++k) {
        vec2 influence = influences[p * u_influences + k];
        normal += influence.y * jointNormal(int(influence.x), restNormals[v].xyz);
    }
    normal = u_meshNormal * normal;
#else
    for (int a = adjacencyStarts[p]; a < adjacencyStarts[p + 1]; ++a) {
        int t = 3 * adjacent[a];
        vec3 corner = skinned(pointTriangles[t]);
        normal += cross(skinned(pointTriangles[t + 1]) - corner, skinned(pointTriangles[t + 2]) - corner);
    }
#endif
#if TANGENTS
    vec3 tangent = vec3(0.0);
    for (int k = 0; k < u_influences; ++k) {
        vec2 influence = influences[p * u_influences + k];
        tangent += influence.y * jointDirection(int(influence.x), restTangents[v].xyz);
    }
    tangent = mat3(u_skelToMesh) * tangent;
    tangents[v] = vec4(length(tangent) > 1e-20 ? normalize(tangent) : restTangents[v].xyz, restTangents[v].w);
#endif
    float len = length(normal);
    normal = len > 1e-20 ? normal / len : vec3(0.0, 1.0, 0.0);
    int base = v * VERTEX_FLOATS;
    vertices[base] = position.x;
    vertices[base + 1] = position.y;
    vertices[base + 2] = position.z;
    vertices[base + 3] = normal.x;
    vertices[base + 4] = normal.y;
    vertices[base + 5] = normal.z;
}
