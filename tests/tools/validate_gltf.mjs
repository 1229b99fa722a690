// Validates glTF files with the Khronos glTF-Validator (npm package gltf-validator, pinned in
// package-lock.json). Prints one JSON line per file: {"file", "numErrors", "numWarnings",
// "numInfos", "messages": [the errors and warnings]}.
// Exit 0 when every file was validated (whatever it found), 3 when the validator cannot be loaded
// (node_modules missing: run scripts/install-deps), 2 on usage or an unreadable file.
//   node tests/tools/validate_gltf.mjs FILE.glb...
import { readFileSync } from 'node:fs';
import { createRequire } from 'node:module';

const require = createRequire(import.meta.url);
let validator;
try {
  validator = require('gltf-validator');
} catch (e) {
  console.error(`validate_gltf: cannot load the npm package gltf-validator (${e.message}); run scripts/install-deps`);
  process.exit(3);
}
const files = process.argv.slice(2);
if (files.length === 0) {
  console.error('usage: validate_gltf.mjs FILE.glb...');
  process.exit(2);
}
for (const file of files) {
  let bytes;
  try {
    bytes = new Uint8Array(readFileSync(file));
  } catch (e) {
    console.error(`validate_gltf: cannot read ${file}: ${e.message}`);
    process.exit(2);
  }
  const report = await validator.validateBytes(bytes, { maxIssues: 100 });
  const issues = report.issues;
  console.log(JSON.stringify({
    file,
    numErrors: issues.numErrors,
    numWarnings: issues.numWarnings,
    numInfos: issues.numInfos,
    messages: issues.messages
      .filter((m) => m.severity <= 1)
      .map((m) => `${m.severity === 0 ? 'error' : 'warning'} ${m.code} at ${m.pointer ?? ''}: ${m.message}`),
  }));
}
