// Checks .glb exports with two independent readers from the npm registry:
// the Khronos glTF-Validator (every file must have 0 errors and 0 warnings)
// and three.js's GLTFLoader (every file must load with one skinned mesh,
// one bone per joint and the `corrected` and `original` animations).
// Usage: node check_gltf.mjs JOINT_COUNT [--animations=A,B,...] FILE.glb...
// (--animations: the sorted animation names expected instead, for a rig
// planned back, which holds its own animations and `corrected`).
// Run from a folder where `gltf-validator` and `three` are installed.
import fs from 'node:fs';
import { createRequire } from 'node:module';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';

const require = createRequire(import.meta.url);
const validator = require('gltf-validator');

const [jointCount, ...rest] = process.argv.slice(2);
const option = rest[0]?.startsWith('--animations=') ? rest.shift() : null;
const expected = option ? option.slice('--animations='.length) : 'corrected,original';
const files = rest;
let failed = 0;

function load(bytes) {
  const ab = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
  return new Promise((resolve, reject) => new GLTFLoader().parse(ab, '', resolve, reject));
}

for (const file of files) {
  const bytes = fs.readFileSync(file);
  const report = await validator.validateBytes(new Uint8Array(bytes), { uri: file, maxIssues: 0 });
  const issues = report.issues;
  const problems = [];
  if (issues.numErrors > 0 || issues.numWarnings > 0) {
    problems.push(`validator: ${issues.numErrors} errors, ${issues.numWarnings} warnings`);
    for (const m of issues.messages.filter((m) => m.severity <= 1)) {
      problems.push(`  ${m.code} at ${m.pointer ?? '-'}: ${m.message}`);
    }
  }
  try {
    const gltf = await load(bytes);
    let skinned = 0;
    let bones = 0;
    gltf.scene.traverse((o) => {
      if (o.isSkinnedMesh) skinned += 1;
      if (o.isBone) bones += 1;
    });
    const names = gltf.animations.map((a) => a.name).sort().join(',');
    if (skinned !== 1) problems.push(`three.js: ${skinned} skinned meshes, expected 1`);
    if (bones !== Number(jointCount)) problems.push(`three.js: ${bones} bones, expected ${jointCount}`);
    if (names !== expected) problems.push(`three.js: animations ${names}, expected ${expected}`);
    const seconds = gltf.animations.map((a) => a.duration.toFixed(3)).join(', ');
    console.log(`${file}: validator ${issues.numErrors} errors, ${issues.numWarnings} warnings, ` +
      `${issues.numInfos} infos; three.js ${bones} bones, animations ${names} (${seconds} s)`);
  } catch (e) {
    problems.push(`three.js GLTFLoader failed: ${e}`);
  }
  if (problems.length > 0) {
    failed += 1;
    console.log(`${file}: FAILED\n  ${problems.join('\n  ')}`);
  }
}
console.log(`${files.length - failed} passed, ${failed} failed`);
process.exit(failed > 0 ? 1 : 0);
