// A full-screen triangle at the far plane; the fragment shader looks the sky up along the view ray.
uniform mat4 u_inverseViewProj;
out vec3 v_direction;

void main() {
    vec2 ndc = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2) * 2.0 - 1.0;
    vec4 farPoint = u_inverseViewProj * vec4(ndc, 1.0, 1.0);
    vec4 nearPoint = u_inverseViewProj * vec4(ndc, -1.0, 1.0);
    v_direction = farPoint.xyz / farPoint.w - nearPoint.xyz / nearPoint.w;
    gl_Position = vec4(ndc, 1.0, 1.0);
}
