// What three.js shows of a `--preset three` bake: the colour (linear, float render target) seen
// along each direction through CubeTextureLoader (PNG faces), HDRCubeTextureLoader (.hdr faces),
// EXRLoader and HDRLoader (lat-long, EquirectangularReflectionMapping), and a LightProbe whose
// SphericalHarmonics3.fromArray takes lightprobe.json's `sh`, lighting a white Lambert sphere (the centre pixel's normal is the direction).
// KTX2Loader's cube (three_cube.ktx2): the same looks, every texel of every face and level as the GPU
// decodes it, and rough spheres whose shader reads the mip level of their roughness.
import * as THREE from 'three';
import { KTX2Loader } from 'three/addons/loaders/KTX2Loader.js';
import { EXRLoader } from 'three/addons/loaders/EXRLoader.js';
import { HDRLoader } from 'three/addons/loaders/HDRLoader.js';
import { HDRCubeTextureLoader } from 'three/addons/loaders/HDRCubeTextureLoader.js';

const SIDE = 9;
const renderer = new THREE.WebGLRenderer({ canvas: document.createElement('canvas') });
const target = new THREE.WebGLRenderTarget(SIDE, SIDE, { type: THREE.FloatType });
const FACES = ['px', 'nx', 'py', 'ny', 'pz', 'nz'].map((face) => `/bake/three_${face}`);

function centre(scene, camera) {
  renderer.setRenderTarget(target);
  renderer.render(scene, camera);
  const pixel = new Float32Array(4);
  renderer.readRenderTargetPixels(target, (SIDE - 1) / 2, (SIDE - 1) / 2, 1, 1, pixel);
  return Array.from(pixel.slice(0, 3));
}

function upFor(d) {
  return Math.abs(d[1]) > 0.9 ? new THREE.Vector3(0, 0, 1) : new THREE.Vector3(0, 1, 0);
}

function background(texture, directions) {
  const scene = new THREE.Scene();
  scene.background = texture;
  const camera = new THREE.PerspectiveCamera(1, 1, 0.1, 10);
  return directions.map((d) => {
    camera.up.copy(upFor(d));
    camera.lookAt(d[0], d[1], d[2]);
    return centre(scene, camera);
  });
}

function lightProbe(json, intensity, directions) {
  const scene = new THREE.Scene();
  const probe = new THREE.LightProbe(new THREE.SphericalHarmonics3().fromArray(json.sh), json.intensity * intensity);
  scene.add(probe);
  scene.add(new THREE.Mesh(new THREE.SphereGeometry(1, 64, 32), new THREE.MeshLambertMaterial({ color: 0xffffff })));
  const camera = new THREE.OrthographicCamera(-0.01, 0.01, 0.01, -0.01, 0.1, 10);
  return directions.map((d) => {
    camera.position.set(3 * d[0], 3 * d[1], 3 * d[2]);
    camera.up.copy(upFor(d));
    camera.lookAt(0, 0, 0);
    return centre(scene, camera);
  });
}

// A float target's texels, row 0 first, RGB.
function readTarget(target) {
  const pixels = new Float32Array(target.width * target.height * 4);
  renderer.readRenderTargetPixels(target, 0, 0, target.width, target.height, pixels);
  return Array.from(pixels.filter((_, i) => i % 4 !== 3));
}

// Texel (column i, row j) of face f looks along major + sc s_axis + tc t_axis, sc = (2i + 1)/n - 1,
// tc = (2j + 1)/n - 1 (renderer/cubemap/faces.py): drawn into an n x n target at window (i, j).
const TEXEL_SHADER = {
  vertexShader: 'void main() { gl_Position = vec4(position.xy, 0.0, 1.0); }',
  fragmentShader: `uniform samplerCube cube; uniform vec3 major, sAxis, tAxis; uniform float n, lod;
    void main() {
      vec2 c = 2.0 * gl_FragCoord.xy / n - 1.0;
      gl_FragColor = vec4(textureLod(cube, major + c.x * sAxis + c.y * tAxis, lod).rgb, 1.0);
    }`,
};

function cubeTexels(cube, faceAxes) {
  const material = new THREE.ShaderMaterial({ ...TEXEL_SHADER, uniforms: {
    cube: { value: cube }, major: { value: new THREE.Vector3() }, sAxis: { value: new THREE.Vector3() },
    tAxis: { value: new THREE.Vector3() }, n: { value: 1 }, lod: { value: 0 } } });
  const scene = new THREE.Scene();
  scene.add(new THREE.Mesh(new THREE.PlaneGeometry(2, 2), material));
  const camera = new THREE.OrthographicCamera();
  const size = cube.image[0].width;
  return cube.image[0].mipmaps.map((_, level) => faceAxes.map(([major, sAxis, tAxis]) => {
    const n = Math.max(1, size >> level);
    const target = new THREE.WebGLRenderTarget(n, n, { type: THREE.FloatType });
    material.uniforms.major.value.fromArray(major);
    material.uniforms.sAxis.value.fromArray(sAxis);
    material.uniforms.tAxis.value.fromArray(tAxis);
    Object.assign(material.uniforms.n, { value: n });
    Object.assign(material.uniforms.lod, { value: level });
    renderer.setRenderTarget(target);
    renderer.render(scene, camera);
    const texels = readTarget(target);
    target.dispose();
    return texels;
  }));
}

// A rough mirror: the reflection R = reflect(-V, N) read from the prefiltered level
// roughness (levels - 1), along three's flipEnvMap (-R.x, R.y, R.z) like three's own cube lookups.
const ROUGH_SHADER = {
  vertexShader: `varying vec3 vNormal, vView;
    void main() {
      vec4 world = modelMatrix * vec4(position, 1.0);
      vNormal = normalize(mat3(modelMatrix) * normal);
      vView = cameraPosition - world.xyz;
      gl_Position = projectionMatrix * viewMatrix * world;
    }`,
  fragmentShader: `uniform samplerCube envMap; uniform float roughness, levels;
    varying vec3 vNormal, vView;
    void main() {
      vec3 r = reflect(-normalize(vView), normalize(vNormal));
      gl_FragColor = vec4(textureLod(envMap, vec3(-r.x, r.yz), roughness * (levels - 1.0)).rgb, 1.0);
    }`,
};

function roughSpheres(cube, looks) {
  const material = new THREE.ShaderMaterial({ ...ROUGH_SHADER, uniforms: {
    envMap: { value: cube }, roughness: { value: 0 }, levels: { value: cube.image[0].mipmaps.length } } });
  const scene = new THREE.Scene();
  scene.add(new THREE.Mesh(new THREE.SphereGeometry(1, 64, 32), material));
  const camera = new THREE.OrthographicCamera(-0.01, 0.01, 0.01, -0.01, 0.1, 10);
  return looks.map(([d, roughness]) => {
    Object.assign(material.uniforms.roughness, { value: roughness });
    camera.position.set(3 * d[0], 3 * d[1], 3 * d[2]);
    camera.up.copy(upFor(d));
    camera.lookAt(0, 0, 0);
    return centre(scene, camera);
  });
}

export async function measureKtx2(directions, faceAxes, roughLooks) {
  const loader = new KTX2Loader().setTranscoderPath('/three/examples/jsm/libs/basis/').detectSupport(renderer);
  const cube = await loader.loadAsync('/bake/three_cube.ktx2');
  loader.dispose();
  return {
    texture: { isCubeTexture: cube.isCubeTexture === true, isCompressedCubeTexture: cube.isCompressedCubeTexture === true,
      levels: cube.image[0].mipmaps.length, size: cube.image[0].width, format: cube.format, type: cube.type },
    ktx2_cube: background(cube, directions),
    texels: cubeTexels(cube, faceAxes),
    rough: roughSpheres(cube, roughLooks),
  };
}

export async function measure(directions, probeIntensity) {
  const png = await new THREE.CubeTextureLoader().loadAsync(FACES.map((f) => `${f}.png`));
  png.colorSpace = THREE.SRGBColorSpace;
  const hdrCube = await new HDRCubeTextureLoader().setDataType(THREE.FloatType).loadAsync(FACES.map((f) => `${f}.hdr`));
  const exr = await new EXRLoader().setDataType(THREE.FloatType).loadAsync('/bake/three_latlong.exr');
  const hdr = await new HDRLoader().setDataType(THREE.FloatType).loadAsync('/bake/three_latlong.hdr');
  for (const t of [exr, hdr]) t.mapping = THREE.EquirectangularReflectionMapping;
  const json = await (await fetch('/bake/lightprobe.json')).json();
  return {
    revision: THREE.REVISION,
    png_faces: background(png, directions),
    hdr_faces: background(hdrCube, directions),
    exr_latlong: background(exr, directions),
    hdr_latlong: background(hdr, directions),
    light_probe: lightProbe(json, probeIntensity, directions),
  };
}
