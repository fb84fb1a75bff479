// What three.js shows of a `--preset three` bake: the colour (linear, float render target) seen
// along each direction through CubeTextureLoader (PNG faces), HDRCubeTextureLoader (.hdr faces),
// EXRLoader and HDRLoader (lat-long, EquirectangularReflectionMapping), and a LightProbe whose
// SphericalHarmonics3.fromArray takes lightprobe.json's `sh`, lighting a white Lambert sphere (the centre pixel's normal is the direction).
import * as THREE from 'three';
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
