// What Filament's web runtime (npm `filament`) makes of a `--preset filament` bake: the IndirectLight of
// createIblFromKtx1(filament_ibl.ktx) (its reflections cube's levels and size, and `shfloats`, the SH it
// read from the file's "sh" key/value), and the colour seen along each direction through a Skybox of
// createSkyFromKtx1(filament_skybox.ktx) and one of the IBL's reflections cube (the skybox reads level
// 0), read back from the canvas: post-processing off, so 8-bit radiance x IBL intensity, no tone map.
const SIDE = 9;
// Frames per look, one per animation frame. Filament skips a frame while the GPU is behind, and a canvas
// is cleared once composited, so the pixel is read in the task of each render (0 where it drew
// nothing) and a look ends when two readings after the first FRAMES agree and are not black.
const FRAMES = 8;
const MAX_FRAMES = 240;

function upFor(d) {
  return Math.abs(d[1]) > 0.9 ? [0, 0, 1] : [0, 1, 0];
}

export async function measure(directions, intensity) {
  await new Promise((resolve) => Filament.init([], resolve));
  const canvas = document.createElement('canvas');
  canvas.width = canvas.height = SIDE;
  document.body.appendChild(canvas);
  const engine = Filament.Engine.create(canvas);
  const gl = canvas.getContext('webgl2'); // Filament's own context: its default framebuffer is read below
  const load = async (name) => new Uint8Array(await (await fetch(`/bake/${name}`)).arrayBuffer());
  const ibl = engine.createIblFromKtx1(await load('filament_ibl.ktx'));
  ibl.setIntensity(intensity); // the skybox's luminance is the IBL's intensity x exposure
  const reflections = ibl.getReflectionsTexture();
  const skybox = engine.createSkyFromKtx1(await load('filament_skybox.ktx'));
  const skies = { skybox, ibl_level0: Filament.Skybox.Builder().environment(reflections).build(engine) };
  const scene = engine.createScene();
  scene.setIndirectLight(ibl);
  const camera = engine.createCamera(Filament.EntityManager.get().create());
  camera.setProjectionFov(1, 1, 0.1, 10, Filament.Camera$Fov.VERTICAL);
  camera.setExposureDirect(1.0);
  const view = engine.createView();
  view.setCamera(camera);
  view.setScene(scene);
  view.setViewport([0, 0, SIDE, SIDE]);
  view.setPostProcessingEnabled(false);
  const swapChain = engine.createSwapChain();
  const renderer = engine.createRenderer();
  const result = {
    ibl: { levels: reflections.getLevels(engine), width: reflections.getWidth(engine, 0), sh: ibl.shfloats },
    sky: { levels: skybox.getTexture().getLevels(engine), width: skybox.getTexture().getWidth(engine, 0) },
  };
  for (const [name, sky] of Object.entries(skies)) {
    scene.setSkybox(sky);
    result[name] = [];
    for (const d of directions) {
      camera.lookAt([0, 0, 0], d, upFor(d));
      let last = null;
      for (let i = 0; ; i++) {
        if (i === MAX_FRAMES) throw new Error(`Filament drew no steady frame in ${MAX_FRAMES} animation frames`);
        await new Promise(requestAnimationFrame);
        renderer.render(swapChain, view);
        const pixel = new Uint8Array(4);
        gl.bindFramebuffer(gl.FRAMEBUFFER, null);
        gl.readPixels((SIDE - 1) / 2, (SIDE - 1) / 2, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel);
        const rgb = Array.from(pixel.slice(0, 3));
        const steady = last !== null && rgb.some((v) => v > 0) && rgb.every((v, k) => v === last[k]);
        if (i >= FRAMES && steady) break;
        last = rgb;
      }
      result[name].push(last.map((v) => v / 255));
    }
  }
  return result;
}
