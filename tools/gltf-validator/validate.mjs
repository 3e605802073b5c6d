// Validate one .glb with the Khronos glTF validator; prints its JSON report on stdout.
// Exit code: 0 when the report has no errors, 1 when it has some, 2 on bad usage.
import { readFileSync } from 'node:fs';
import { basename } from 'node:path';
import validator from 'gltf-validator';

const path = process.argv[2];
if (!path) {
  console.error('usage: node validate.mjs MODEL.glb');
  process.exit(2);
}
const report = await validator.validateBytes(new Uint8Array(readFileSync(path)), {
  uri: basename(path),
  maxIssues: 200,
  // a .glb made by heritage-nerf has no external resources: refuse any the file asks for
  externalResourceFunction: (uri) => Promise.reject(new Error(`external resource ${uri}`)),
});
process.stdout.write(JSON.stringify(report, null, 2) + '\n');
process.exit(report.issues.numErrors > 0 ? 1 : 0);
