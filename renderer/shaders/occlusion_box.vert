// Occlusion tests (renderer/shading/occlusion.py): world-space triangles of bounding boxes.
in vec3 in_position;
uniform mat4 u_viewProj;

void main() {
    gl_Position = u_viewProj * vec4(in_position, 1.0);
}
