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

Godot 4 (PanoramaSkyMaterial; servers/rendering/renderer_rd/shaders/environment/sky.glsl): a sky
direction g (Godot: Y-up, right-handed, the stage's own axes) reads u = atan2(g_x, -g_z) / 2 pi wrapped to
[0, 1), v = acos(g_y) / pi, v = 0 at the file's top row: pixel (x, y) looks along
    theta = 2 pi (x + 1/2)/W, phi = pi (y + 1/2)/H, d = (sin phi sin theta, cos phi, -sin phi cos theta)
(-Z at the left edge, +X at 1/4 W, +Z at the centre).

Unity (Skybox/Panoramic, Latitude Longitude Layout: ToRadialCoords of Skybox-Panoramic.shader): a Unity
direction w (Y-up, left-handed) reads u = 1/2 - atan2(w_z, w_x) / 2 pi, v = 1 - acos(w_y) / pi, v = 0 at
the bottom row. Unity's USD importer inverts the forward axis (usd-unity-sdk, BasisTransformation):
w = (x, y, -z) of a stage direction. Pixel (x, y) looks along
    lon = 2 pi (1/2 - (x + 1/2)/W), lat = pi (y + 1/2)/H, w = (sin lat cos lon, cos lat, sin lat sin lon)
(+X at the centre, stage -Z (Unity +Z) at 1/4 W).

Unreal (a long-lat .hdr/.exr imported as a TextureCube; TextureCompressorModule.cpp's
TransformSideToWorldSpace and DirectionToLongLat): a UE direction w (Z-up, left-handed) reads
u = (1 + atan2(w_x, -w_y) / pi) / 2, v = acos(w_z) / pi, v = 0 at the top row. Unreal's USD importer
maps a Y-up stage by w = (x, z, y) (UsdToUnreal::ConvertVector). Pixel (x, y) looks along
    lon = pi (2 (x + 1/2)/W - 1), lat = pi (y + 1/2)/H, w = (sin lat sin lon, -sin lat cos lon, cos lat)
(UE -Y = stage -Z at the centre, UE +X = stage +X at 3/4 W).

glTF EXT_lights_image_based: glTF is Y-up and right-handed like the stage (rotation [0, 0, 0, 1]).
specularImages[m] are GL faces px nx py ny pz nz of mip m (the raw faces, first row = t = 0 as glTF's
texture space uploads it), as RGBD PNGs: Babylon.js' toRGBD, D = clamp(floor(max(255 / max(r, g, b), 1))
/ 255, 0, 1), rgb = (L D)^(1/2.2), a = D, and fromRGBD L = rgb^2.2 / a. irradianceCoefficients are the
SH of the irradiance, A_l c_k in sh.py's order and basis (l00, l1-1, l10, l11, l2-2, ..., l22).

Filament (cmgen --format=ktx --deploy, tools/cmgen/src/cmgen.cpp; libs/ibl; IndirectLight.cpp; shaders'
light_indirect.fs): NAME_ibl.ktx is a KTX1 cube of GL_R11F_G11F_B10F whose level m (of L, from N x N down to
16 x 16, IBL_DEFAULT_MIN_LOD_SIZE; to 1 x 1 when N <= 16) is GGX-prefiltered for perceptual roughness
r_m = 1 - sqrt(1 - m/(L - 1)) (cmgen's lodToPerceptualRoughness), the inverse of the shader's
lod = (L - 1) r (2 - r) (perceptualRoughnessToLod, iblRoughnessOneLevel = getLevelCount() - 1);
NAME_skybox.ktx is level 0 alone. sh.txt (and the ibl's "sh" key/value) are cmgen's "pre-scaled" irradiance
SH (CubemapSH::computeIrradianceSH3Bands): nine RGB F_k with sum_k F_k p_k(n) = E(n)/pi (Filament's
Lambert 1/pi folded in), p_k = 1, y, z, x, yx, yz, 3z^2 - 1, zx, x^2 - y^2, so F_k = A_l K_k c_k / pi in
sh.py's terms: IndirectLight.Builder.irradiance(3, sh) takes them as they are. Filament is Y-up and
right-handed like the stage, and its cube lookup (Skybox, IBL) reads GL faces along the world direction
itself, rows as uploaded: the files hold the raw faces, no mirror (cmgen's default mirror is of its input
lat-long, seen from inside; checked in Filament's web runtime).

SH9: three.js' SphericalHarmonics3 stores coefficients 0..8 as the Vector3 of
1, y, z, x, xy, yz, 3z^2 - 1, xz, x^2 - y^2 in world coordinates (LightProbe irradiance
sum_k A_l c_k Y_k(n), unflipped), which is sh.py's order and basis: no change of basis.
"""

from __future__ import annotations

import numpy as np

from ..errors import BadOption
from .faces import face_directions
from .layouts import check_faces, nearest_texels, sample_cubemap
from .sh import COSINE_LOBE, SH_BAND, sh9_shader_uniform

THREE_CUBE_MIRROR = np.diag([-1.0, 1.0, 1.0])  # three.js flipEnvMap: the texture is read along M d
# Blender world direction of a Y-up stage direction d: b = BLENDER_FROM_STAGE d (+90 degrees about X)
BLENDER_FROM_STAGE = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
LATLONG_CENTRED_X = "equirect-centre-x"  # convention name of the three.js / Blender lat-long
RGBD_MAX_RANGE = 255.0  # Babylon.js rgbdMaxRange: the largest radiance an RGBD texel holds
RGBD_GAMMA = 2.2  # Babylon.js LinearEncodePowerApprox: RGBD's rgb is (L D)^(1/2.2)
FILAMENT_MIN_LOD_SIZE = 16  # cmgen IBL_DEFAULT_MIN_LOD_SIZE: the prefiltered chain stops at 16 x 16
GLTF_MIN_MIP_SIZE = 16  # EXT_lights_image_based: the chain ends at about 16 x 16, the runtime makes the rest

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
    "godot": {
        "latlong": "godot-panorama: u = atan2(x, -z)/2pi in [0, 1), v = acos(y)/pi (top row v = 0), stage axes "
                   "(Y-up, right-handed)",
    },
    "unity": {
        "latlong": "unity-panoramic: u = 1/2 - atan2(w_z, w_x)/2pi, v = 1 - acos(w_y)/pi (bottom row v = 0), "
                   "w = (x, y, -z) (Unity's USD importer)",
        "up_axis": "Y-up, left-handed: Unity +Z is the stage's -Z",
    },
    "unreal": {
        "latlong": "unreal-longlat-cube: u = (1 + atan2(w_x, -w_y)/pi)/2, v = acos(w_z)/pi (top row v = 0), "
                   "w = (x, z, y) (Unreal's USD importer)",
        "up_axis": "Z-up, left-handed: UE (X, Y, Z) = stage (X, Z, Y)",
    },
    "gltf": {
        "cube": "EXT_lights_image_based specularImages: GL faces px nx py ny pz nz per mip, first row t = 0, "
                "RGBD PNG (Babylon.js toRGBD: gamma 2.2, D = floor(255/max)/255)",
        "sh9": "irradianceCoefficients: A_l c_k (irradiance), manifest sh9 order and basis, glTF axes = stage",
    },
    "filament": {
        "cube": "filament-ktx1: filament_ibl.ktx (KTX1 cube, GL_R11F_G11F_B10F, levels N down to 16, level m "
                "GGX-prefiltered for perceptual roughness 1 - sqrt(1 - m/(L-1)), Filament's lod = (L-1) r (2 - r)) and "
                "filament_skybox.ktx (level 0), the raw GL faces +X -X +Y -Y +Z -Z (Filament reads them along d)",
        "sh9": "sh.txt: cmgen's pre-scaled irradiance SH, F_k = A_l K_k c_k / pi (sum F_k p_k(n) = E(n)/pi), "
               "Filament's axes = stage, for IndirectLight.Builder.irradiance(3, sh)",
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
    "godot": """Godot 4: files of this bake and how to use them (no fix-up needed)

godot_latlong.exr, godot_latlong.hdr  panorama (equirectangular), linear radiance, Godot's axes (Y-up,
    right-handed: the stage's own)
    Import the file (Import dock: Texture2D, HDR as is), then WorldEnvironment > Environment >
    Background: Sky, Sky > Sky Material: New PanoramaSkyMaterial > Panorama: godot_latlong.exr.
    Ambient light and reflections: Sky. Leave Sky Rotation at 0.
""",
    "unity": """Unity: files of this bake and how to use them (no fix-up needed)

unity_latlong.exr, unity_latlong.hdr  latitude-longitude panorama, linear radiance, Unity's left-handed
    Y-up axes: Unity +Z is the stage's -Z, as Unity's USD importer (com.unity.formats.usd) maps it
    Texture import settings: Texture Shape 2D, sRGB off, Wrap Mode Clamp, Generate Mip Maps on.
    Material: Shader Skybox/Panoramic, Mapping Latitude Longitude Layout, Image Type 360 Degrees,
    Rotation 0, Exposure 1; Lighting > Environment > Skybox Material: that material.
""",
    "unreal": """Unreal Engine: files of this bake and how to use them (no fix-up needed)

unreal_latlong.exr, unreal_latlong.hdr  long-lat panorama, linear radiance, Unreal's Z-up left-handed
    axes: UE (X, Y, Z) = stage (X, Z, Y), as Unreal's USD importer maps a Y-up stage
    Import unreal_latlong.hdr (or .exr): Unreal makes a TextureCube from a long-lat image.
    Sky Light: Source Type SLS Specified Cubemap, Cubemap: that texture, Source Cubemap Angle 0.
""",
    "gltf": """glTF 2.0: files of this bake and how to use them (no fix-up needed)

gltf_ibl.gltf  a glTF asset whose scene 0 uses EXT_lights_image_based light 0: irradianceCoefficients
    (the irradiance's SH, 9 x 3), specularImageSize and specularImages (per mip, faces px nx py ny pz nz)
gltf_specular_M_FACE.png  the GGX-prefiltered cube, mip M, RGBD-packed HDR (alpha = D, radiance =
    rgb^2.2 / D), levels down to 16 x 16 (the runtime makes the rest)
    Load gltf_ibl.gltf with a runtime that implements EXT_lights_image_based (Babylon.js'
    glTF loader), or merge its `extensions`, `extensionsUsed`, `images` and the scene's extension into
    your own asset. glTF's axes are the stage's (Y-up, right-handed): rotation [0, 0, 0, 1].
""",
    "filament": """Filament: files of this bake and how to load them (no fix-up needed)

filament_ibl.ktx  the IBL as cmgen --format=ktx --deploy writes it: a KTX1 cube, GL_R11F_G11F_B10F,
    linear radiance, the GGX-prefiltered chain from N x N down to 16 x 16 (level m of L for perceptual
    roughness 1 - sqrt(1 - m/(L - 1)), the inverse of Filament's lod = (L - 1) r (2 - r)); its "sh"
    key/value holds the irradiance SH of sh.txt
filament_skybox.ktx  the sky: a KTX1 cube, GL_R11F_G11F_B10F, level 0 (unfiltered)
sh.txt  3 bands, 9 RGB coefficients, cmgen's pre-scaled irradiance form (one "(r, g, b); // Llm" a line)
    C++ (libs/ktxreader, libs/image):
        auto* iblKtx = new image::Ktx1Bundle(data, size);
        float3 sh[9]; iblKtx->getSphericalHarmonics(sh);   // or parse sh.txt
        Texture* cube = ktxreader::Ktx1Reader::createTexture(engine, iblKtx, false);
        IndirectLight* ibl = IndirectLight::Builder().reflections(cube).irradiance(3, sh).build(*engine);
        scene->setIndirectLight(ibl);
        Skybox* sky = Skybox::Builder().environment(
            ktxreader::Ktx1Reader::createTexture(engine, skyKtx, false)).build(*engine);
        scene->setSkybox(sky);
    JavaScript (npm filament):
        const ibl = engine.createIblFromKtx1('filament_ibl.ktx');   // ibl.shfloats: the 27 SH numbers
        scene.setIndirectLight(ibl);
        scene.setSkybox(engine.createSkyFromKtx1('filament_skybox.ktx'));
    The radiance is the bake's, linear: Filament scales the sky and the IBL by the IndirectLight's
    intensity x the camera's exposure (iblLuminance; the default intensity is 30000), so
    ibl.setIntensity(1 / exposure) shows it unscaled.
    No rotation: Filament's axes are the stage's (Y-up, right-handed).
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


def _pixel_angles(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(x + 1/2)/W and (y + 1/2)/H at every pixel, (H, W) each."""
    return np.meshgrid((np.arange(width) + 0.5) / width, (np.arange(height) + 0.5) / height, indexing="xy")


def godot_latlong_directions(height: int, width: int) -> np.ndarray:
    """Stage directions (H, W, 3) of Godot's panorama pixel centres (module docstring)."""
    u, v = _pixel_angles(height, width)
    theta, phi = 2.0 * np.pi * u, np.pi * v
    return np.stack([np.sin(phi) * np.sin(theta), np.cos(phi), -np.sin(phi) * np.cos(theta)], axis=-1)


def unity_latlong_directions(height: int, width: int) -> np.ndarray:
    """Stage directions (H, W, 3) of Unity's panoramic pixel centres: w = (x, y, -z) undone."""
    u, v = _pixel_angles(height, width)
    lon, lat = 2.0 * np.pi * (0.5 - u), np.pi * v
    w = np.stack([np.sin(lat) * np.cos(lon), np.cos(lat), np.sin(lat) * np.sin(lon)], axis=-1)
    return w * np.array([1.0, 1.0, -1.0])


def unreal_latlong_directions(height: int, width: int) -> np.ndarray:
    """Stage directions (H, W, 3) of Unreal's long-lat pixel centres: w = (x, z, y) undone."""
    u, v = _pixel_angles(height, width)
    lon, lat = np.pi * (2.0 * u - 1.0), np.pi * v
    w = np.stack([np.sin(lat) * np.sin(lon), -np.sin(lat) * np.cos(lon), np.cos(lat)], axis=-1)
    return w[..., [0, 2, 1]]


# Each lat-long preset's pixel-centre directions, in stage coordinates.
LATLONG_DIRECTIONS = {"three": latlong_centred_x_directions, "blender": latlong_centred_x_directions,
                      "godot": godot_latlong_directions, "unity": unity_latlong_directions,
                      "unreal": unreal_latlong_directions}


def preset_latlong(faces, preset: str) -> np.ndarray:
    """`preset`'s lat-long of a cubemap, (2N, 4N, C) float32, bilinear across edges."""
    a = check_faces(faces)
    n = a.shape[1]
    return sample_cubemap(a, LATLONG_DIRECTIONS[preset](2 * n, 4 * n))


def rgbd_encode(linear) -> np.ndarray:
    """Babylon.js' toRGBD of linear RGB (..., 3): (..., 4) uint8, rgb = (L D)^(1/2.2), a = D (module
    docstring); radiance above RGBD_MAX_RANGE clamps."""
    rgb = np.maximum(np.asarray(linear, np.float64)[..., :3], 0.0)
    peak = np.maximum(rgb.max(axis=-1, keepdims=True), 1e-7)
    d = np.clip(np.floor(np.maximum(RGBD_MAX_RANGE / peak, 1.0)) / 255.0, 0.0, 1.0)
    encoded = np.concatenate([np.clip(rgb * d, 0.0, 1.0) ** (1.0 / RGBD_GAMMA), d], axis=-1)
    return np.round(encoded * 255.0).astype(np.uint8)


def rgbd_decode(pixels) -> np.ndarray:
    """Babylon.js' fromRGBD of 8-bit RGBD (..., 4): linear RGB (..., 3) float64."""
    p = np.asarray(pixels, np.float64) / 255.0
    return p[..., :3] ** RGBD_GAMMA / np.maximum(p[..., 3:], 1.0 / 255.0)


def gltf_irradiance_coefficients(sh9) -> list[list[float]]:
    """EXT_lights_image_based irradianceCoefficients (9 x 3): the irradiance's SH, A_l c_k."""
    c = np.asarray(sh9, np.float64)
    if c.shape != (9, 3):
        raise BadOption(f"SH9 coefficients must be 9 x 3 (got shape {c.shape})")
    return (c * COSINE_LOBE[SH_BAND][:, None]).tolist()


def filament_level_count(size: int) -> int:
    """Levels of cmgen's prefiltered chain for N x N faces: N down to FILAMENT_MIN_LOD_SIZE, or to 1 x 1
    when N <= FILAMENT_MIN_LOD_SIZE."""
    base, lowest = int(size).bit_length() - 1, FILAMENT_MIN_LOD_SIZE.bit_length() - 1
    return base + 1 - (lowest if lowest < base else 0)


def filament_level_roughness(level: int, levels: int) -> float:
    """Perceptual roughness cmgen prefilters level `level` of `levels` with: 1 - sqrt(1 - m/(L - 1))."""
    return 1.0 - float(np.sqrt(1.0 - min(level / (levels - 1), 1.0))) if levels > 1 else 0.0


def filament_sh(sh9) -> np.ndarray:
    """cmgen's pre-scaled irradiance SH (9, 3) of radiance SH9: F_k = A_l K_k c_k / pi."""
    return np.asarray(sh9_shader_uniform(sh9), np.float64) / np.pi


def filament_sh_text(sh9) -> str:
    """sh.txt as cmgen writes it: one `(r, g, b); // Llm, irradiance, pre-scaled base` a coefficient."""
    names = [f"L{band}{m}" for band in range(3) for m in range(-band, band + 1)]
    return "".join(f"({r:18.15f}, {g:18.15f}, {b:18.15f}); // {name}, irradiance, pre-scaled base\n"
                   for (r, g, b), name in zip(filament_sh(sh9), names))


def filament_sh_metadata(sh9) -> str:
    """The KTX "sh" value cmgen writes into NAME_ibl.ktx: `r g b` a line, the coefficients of sh.txt."""
    return "".join(f"{r:.9g} {g:.9g} {b:.9g}\n" for r, g, b in filament_sh(sh9))


def three_light_probe(sh9) -> dict:
    """LightProbe.toJSON's `intensity` (1) and `sh`: the 27 numbers SphericalHarmonics3.fromArray
    takes (coefficient k's r, g, b at 3k..3k+2)."""
    c = np.asarray(sh9, np.float64)
    if c.shape != (9, 3):
        raise BadOption(f"SH9 coefficients must be 9 x 3 (got shape {c.shape})")
    return {"intensity": 1.0, "sh": [float(v) for v in c.reshape(-1)]}

