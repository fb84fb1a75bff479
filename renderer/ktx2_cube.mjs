// A KTX2 cube map in UASTC HDR 4x4 with a given mip chain (renderer/ktx2.py runs it):
//   node ktx2_cube.mjs NODE_MODULES OUT.ktx2 L0_px.exr ... L0_nz.exr L1_px.exr ... (6 per level)
// Basis Universal's encoder (npm ktx2-encoder's build of its wasm) encodes each level's six faces
// as one mip-less cube; ktx-parse then writes one container whose level m is the m-th encode's only
// level. UASTC HDR 4x4 blocks are compressed independently (no supercompression, no global codebook),
// so a level's blocks do not depend on the other levels; vkFormat, DFD and KTXmapRange are the same
// for every level. The encoder's own progress lines go to stdout; nothing else is printed.
import { readFileSync, writeFileSync } from 'node:fs';
import { join } from 'node:path';
import { pathToFileURL } from 'node:url';

const [nodeModules, outPath, ...faceFiles] = process.argv.slice(2);
if (!outPath || faceFiles.length === 0 || faceFiles.length % 6 !== 0) {
  console.error('usage: node ktx2_cube.mjs NODE_MODULES OUT.ktx2 FACE.exr x 6 per level');
  process.exit(2);
}
const load = (entry) => import(pathToFileURL(join(nodeModules, entry)).href);  // each package's ESM entry
const { encodeToKTX2 } = await load('ktx2-encoder/dist/node/index.js');
const { read, write } = await load('ktx-parse/dist/index.mjs');

const levels = [];
let base = null;
for (let start = 0; start < faceFiles.length; start += 6) {
  const faces = faceFiles.slice(start, start + 6).map((file) => new Uint8Array(readFileSync(file)));
  const encoded = read(await encodeToKTX2(faces, {
    isHDR: true, imageType: 'exr', generateMipmap: false, needSupercompression: false,
  }));
  if (encoded.faceCount !== 6 || encoded.levels.length !== 1) {
    throw new Error(`level ${start / 6}: the encoder wrote ${encoded.faceCount} faces, ${encoded.levels.length} levels`);
  }
  base ??= encoded;
  levels.push(encoded.levels[0]);
}
base.levels = levels;
base.levelCount = levels.length;
writeFileSync(outPath, write(base));
