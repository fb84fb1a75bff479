// What the mesh vertex shader hands on (through the capture geometry shader) to the fragment
// shader: the surface attributes, or with SHADE_PER_VERTEX the colour already shaded per vertex.
#ifndef SHADE_PER_VERTEX
#define SHADE_PER_VERTEX 0
#endif
// a normal map bound (MATERIAL_TEXTURES bit SLOT_NORMAL): the program reads and hands on tangents
#define NORMAL_MAPPED ((MATERIAL_TEXTURES >> SLOT_NORMAL) & 1)

struct SurfaceVaryings {
#if SHADE_PER_VERTEX
    vec3 shaded;        // shadeSurface() at the vertex: premultiplied radiance
#else
    vec3 worldPos;
    vec3 normal;
    vec2 uv;
    vec3 color;
#if NORMAL_MAPPED
    vec4 tangent;       // world tangent, bitangent sign in w
#endif
#endif
};
