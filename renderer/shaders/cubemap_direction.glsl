// Direction seen by cube texel coordinates (sc, tc) in [-1, 1] of face 0..5 (+X -X +Y -Y +Z -Z),
// GL's cube map convention; the table is SPEC §4's `faces` layout.
vec3 cubeDirection(int face, vec2 c) {
    float sc = c.x, tc = c.y;
    if (face == 0) return vec3(1.0, -tc, -sc);
    if (face == 1) return vec3(-1.0, -tc, sc);
    if (face == 2) return vec3(sc, 1.0, tc);
    if (face == 3) return vec3(sc, -1.0, -tc);
    if (face == 4) return vec3(sc, -tc, 1.0);
    return vec3(-sc, -tc, -1.0);
}
