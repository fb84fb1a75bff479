// Lines (draw-mode bounds and origins, probe boxes): world-space line vertices with a colour each.
in vec3 in_position;
in vec3 in_color;
uniform mat4 u_viewProj;
out vec3 v_color;

void main() {
    v_color = in_color;
    gl_Position = u_viewProj * vec4(in_position, 1.0);
}
