"""Engine presets (SPEC §4): how three.js and Blender read cube maps, lat-long maps and SH9, written
as the change from the `faces` / `latlong` conventions of faces.py and layouts.py.

three.js (CubeTextureLoader, HDRCubeTextureLoader): the six images go to GL faces px nx py ny pz nz
unflipped (CubeTexture.flipY = false), but every CubeTexture that is not a render target is looked up
along diag(-1, 1, 1) d (the `flipEnvMap` uniform). A three face texel with GL direction g therefore
holds the radiance along M g, M = THREE_CUBE_MIRROR: raw px and nx swapped and every face mirrored
left-right, an exact permutation of texels.

three.js (EXRLoader, RGBELoader with EquirectangularReflectionMapping, shader `equirectUv`):
u = atan2(z, x) / 2 pi + 1/2, v = asin(y) / pi + 1/2, v = 1 at the file's top row, texel centres at
(x + 1/2)/W: pixel (x, y) of a W x H file looks along

    theta = 2 pi ((x + 1/2)/W - 1/2), phi = pi (1/2 - (y + 1/2)/H)
    d = (cos phi cos theta, sin phi, cos phi sin theta)          +X at the centre, +Z at 3/4 W

Blender (World > Environment Texture, equirectangular, Z-up): u = -atan2(b_y, b_x) / 2 pi + 1/2,
v = atan2(b_z, hypot(b_x, b_y)) / pi + 1/2 of a Blender direction b. Blender's USD importer maps a
Y-up stage to Z-up by +90 degrees about X: b = (x, -z, y). Substituted, pixel (x, y) looks along the
same d as three.js', so both presets share LATLONG_CENTRED_X.

SH9: three.js' SphericalHarmonics3 stores coefficients 0..8 as the Vector3 of
1, y, z, x, xy, yz, 3z^2 - 1, xz, x^2 - y^2 in world coordinates (LightProbe irradiance
sum_k A_l c_k Y_k(n), unflipped), which is sh.py's order and basis: no change of basis.
"""

from __future__ import annotations

import numpy as np

from ..errors import BadOption
from .faces import face_directions
from .layouts import check_faces, nearest_texels, sample_cubemap

THREE_CUBE_MIRROR = np.diag([-1.0, 1.0, 1.0])  # three.js flipEnvMap: the texture is read along M d
# Blender world direction of a Y-up stage direction d: b = BLENDER_FROM_STAGE d (+90 degrees about X)
BLENDER_FROM_STAGE = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
LATLONG_CENTRED_X = "equirect-centre-x"  # convention name of the three.js / Blender lat-long

# The conventions each preset's files follow, as the manifest names them.
PRESET_CONVENTIONS = {
    "raw": {},
    "three": {
        "cube": "three-cubetexture: GL faces px nx py ny pz nz read along diag(-1, 1, 1) d (flipEnvMap), flipY false",
        "latlong": f"{LATLONG_CENTRED_X}: u = atan2(z, x)/2pi + 1/2, v = asin(y)/pi + 1/2 (top row v = 1)",
        "sh9": "THREE.SphericalHarmonics3 order and basis = manifest sh9 (no change): lightprobe.json sh is "
               "SphericalHarmonics3.toArray, intensity LightProbe.intensity",
        "png": "sRGB-encoded radiance (texture.colorSpace = SRGBColorSpace)",
        "ktx2": "three_cube.ktx2: KTX2 cube, UASTC HDR 4x4 (Basis Universal), the faces of three-cubetexture, "
                "level m = the bake's mip m (perceptual roughness m/(M-1)), KTX2Loader gives a CompressedCubeTexture",
    },
    "blender": {
        "latlong": f"{LATLONG_CENTRED_X}: Blender Environment Texture, Z-up b = (x, -z, y) of the Y-up stage "
                   "(Blender's USD importer: +90 degrees about X)",
        "up_axis": "Z-up, +90 degrees about X from the stage's Y-up",
    },
}


# README.txt of a preset's bake: its files and the import steps that need no fix-up.
PRESET_README = {
    "three": """three.js: files of this bake and how to load them (no fix-up needed)

three_px.png ... three_nz.png  cube faces, sRGB-encoded radiance
    const cube = new THREE.CubeTextureLoader().load(['three_px.png', 'three_nx.png', 'three_py.png',
        'three_ny.png', 'three_pz.png', 'three_nz.png']);
    cube.colorSpace = THREE.SRGBColorSpace; scene.background = cube; scene.environment = cube;
three_px.hdr ... three_nz.hdr  cube faces, linear radiance (Radiance RGBE)
    new HDRCubeTextureLoader().load([...the six names...], (cube) => { scene.environment = cube; });
three_cube.ktx2  cube, linear radiance, UASTC HDR 4x4, the bake's whole mip chain (with --mips): level m
    is GGX-prefiltered for perceptual roughness m / (levels - 1)
    const ktx2 = new KTX2Loader().setTranscoderPath('three/examples/jsm/libs/basis/').detectSupport(renderer);
    const cube = await ktx2.loadAsync('three_cube.ktx2');  // a CompressedCubeTexture
    scene.background = cube;
    (MeshStandardMaterial re-prefilters any environment with PMREMGenerator; a shader of your own reads
    the chain as textureLod(envMap, vec3(-r.x, r.yz), roughness * (levels - 1)).)
three_latlong.exr, three_latlong.hdr  lat-long, linear radiance
    new EXRLoader().load('three_latlong.exr', (t) => { t.mapping = THREE.EquirectangularReflectionMapping;
        scene.background = t; scene.environment = t; });
    (HDRLoader, RGBELoader before r180, for three_latlong.hdr)
lightprobe.json  SH9 irradiance
    const probe = await (await fetch('lightprobe.json')).json();
    scene.add(new THREE.LightProbe(new THREE.SphericalHarmonics3().fromArray(probe.sh), probe.intensity));
""",
    "blender": """Blender: files of this bake and how to use them (no fix-up needed)

blender_latlong.exr, blender_latlong.hdr  lat-long, linear radiance, Blender's Z-up world
    World Properties > Surface > Color: Environment Texture > Open blender_latlong.exr
    (Projection Equirectangular, Color Space Linear Rec.709, no Mapping node).
    The stage's Y-up is mapped as Blender's USD importer maps it (+90 degrees about X), so the
    environment lines up with the scene imported by File > Import > Universal Scene Description.
""",
}


def remap_faces(faces, mirror: np.ndarray) -> np.ndarray:
    """Faces whose texel with GL direction g holds the input's radiance along mirror @ g, for a
    signed permutation `mirror` (texel centres map onto texel centres: an exact copy)."""
    a = check_faces(faces)
    n = a.shape[1]
    face, column, row = nearest_texels(face_directions(n) @ np.asarray(mirror, np.float64).T, n)
    return a[face, row, column]


def three_faces(faces) -> np.ndarray:
    """The six faces as three.js' CubeTextureLoader / HDRCubeTextureLoader expect them."""
    return remap_faces(faces, THREE_CUBE_MIRROR)


def latlong_centred_x_directions(height: int, width: int) -> np.ndarray:
    """Directions (H, W, 3) of the three.js / Blender lat-long's pixel centres (module docstring)."""
    theta = 2.0 * np.pi * ((np.arange(width) + 0.5) / width - 0.5)
    phi = np.pi * (0.5 - (np.arange(height) + 0.5) / height)
    t, p = np.meshgrid(theta, phi, indexing="xy")
    return np.stack([np.cos(p) * np.cos(t), np.sin(p), np.cos(p) * np.sin(t)], axis=-1)


def to_latlong_centred_x(faces) -> np.ndarray:
    """The three.js / Blender lat-long of a cubemap, (2N, 4N, C) float32, bilinear across edges."""
    a = check_faces(faces)
    n = a.shape[1]
    return sample_cubemap(a, latlong_centred_x_directions(2 * n, 4 * n))


def three_light_probe(sh9) -> dict:
    """LightProbe.toJSON's `intensity` (1) and `sh`: the 27 numbers SphericalHarmonics3.fromArray
    takes (coefficient k's r, g, b at 3k..3k+2)."""
    c = np.asarray(sh9, np.float64)
    if c.shape != (9, 3):
        raise BadOption(f"SH9 coefficients must be 9 x 3 (got shape {c.shape})")
    return {"intensity": 1.0, "sh": [float(v) for v in c.reshape(-1)]}

