// Full-screen triangle into all six faces of a layered cube target in one instanced draw:
// instance k writes layer k. v_coord is the (sc, tc) cube coordinate of the fragment.
out vec2 v_coord;
flat out int v_face;

void main() {
    vec2 ndc = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2) * 2.0 - 1.0;
    v_coord = ndc;
    v_face = gl_InstanceID;
    gl_Layer = gl_InstanceID;
    gl_Position = vec4(ndc, 0.0, 1.0);
}
