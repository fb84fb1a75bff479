// Single-pass cubemap capture: each triangle is projected with the six face view-projections and
// emitted, with gl_Layer = face, only to the faces of its run's mask (CPU culling per object and
// cluster, passed on by the vertex shader) whose frustum it touches (all three vertices outside
// one clip plane => skipped), or to every face of the mask with u_keepAllTriangles (the original
// scheme, for benchmarks). The `gs` strategy draws the runs whose mask holds a single face with the
// instanced program instead (renderer/capture/cube.py).
layout(triangles) in;
layout(triangle_strip, max_vertices = 18) out;

uniform mat4 u_faceViewProj[CUBE_FACES];
uniform bool u_keepAllTriangles;
flat in int faceMask[];

#include "surface_varyings.glsl"

in Surface {
    SurfaceVaryings v;
} gs_in[];

out Surface {
    SurfaceVaryings v;
} gs_out;

bool outsideFrustum(vec4 a, vec4 b, vec4 c) {
    return (a.x > a.w && b.x > b.w && c.x > c.w) || (a.x < -a.w && b.x < -b.w && c.x < -c.w)
        || (a.y > a.w && b.y > b.w && c.y > c.w) || (a.y < -a.w && b.y < -b.w && c.y < -c.w)
        || (a.z > a.w && b.z > b.w && c.z > c.w) || (a.z < -a.w && b.z < -b.w && c.z < -c.w);
}

void emitToFace(int face) {
    vec4 clip[3];
    for (int k = 0; k < 3; ++k) clip[k] = u_faceViewProj[face] * gl_in[k].gl_Position;
    if (!u_keepAllTriangles && outsideFrustum(clip[0], clip[1], clip[2])) return;
    for (int k = 0; k < 3; ++k) {
        gl_Layer = face;
        gl_Position = clip[k];
        gs_out.v = gs_in[k].v;
        EmitVertex();
    }
    EndPrimitive();
}

void main() {
    for (int face = 0; face < CUBE_FACES; ++face) {
        if ((faceMask[0] & (1 << face)) != 0) emitToFace(face);
    }
}
