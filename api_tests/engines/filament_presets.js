// What Filament's web runtime (npm `filament`) makes of a `--preset filament` bake: the IndirectLight of
// createIblFromKtx1(filament_ibl.ktx) (its reflections cube's levels and size, and `shfloats`, the SH it
// read from the file's "sh" key/value) and the Skybox of createSkyFromKtx1(filament_skybox.ktx).
export async function measure() {
  await new Promise((resolve) => Filament.init([], resolve));
  const canvas = document.createElement('canvas');
  document.body.appendChild(canvas);
  const engine = Filament.Engine.create(canvas);
  const load = async (name) => new Uint8Array(await (await fetch(`/bake/${name}`)).arrayBuffer());
  const ibl = engine.createIblFromKtx1(await load('filament_ibl.ktx'));
  const reflections = ibl.getReflectionsTexture();
  const sky = engine.createSkyFromKtx1(await load('filament_skybox.ktx')).getTexture();
  return {
    ibl: { levels: reflections.getLevels(engine), width: reflections.getWidth(engine, 0), sh: ibl.shfloats },
    skybox: { levels: sky.getLevels(engine), width: sky.getWidth(engine, 0) },
  };
}
