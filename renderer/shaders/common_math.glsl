// Shared constants and small helpers.
const float PI = 3.14159265358979;
const float INV_PI = 0.31830988618379;

float saturate(float x) { return clamp(x, 0.0, 1.0); }
vec3 saturate(vec3 x) { return clamp(x, 0.0, 1.0); }
float maxComponent(vec3 v) { return max(v.x, max(v.y, v.z)); }
