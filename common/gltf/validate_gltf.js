// Runs the Khronos glTF-Validator on one file and prints its JSON report to stdout.
// Usage: node validate_gltf.js <validator package dir> <file.glb>
'use strict';
const fs = require('fs');
const path = require('path');
const [validatorDir, file] = process.argv.slice(2);
if (!validatorDir || !file) {
  console.error('usage: node validate_gltf.js <gltf-validator dir> <file>');
  process.exit(2);
}
let validator;
try {
  validator = require(path.resolve(validatorDir));
} catch (e) {
  console.error('cannot load gltf-validator from ' + validatorDir + ' (run scripts/fetch_assets): ' + e.message);
  process.exit(3);
}
const data = new Uint8Array(fs.readFileSync(file));
validator.validateBytes(data, {uri: path.basename(file), maxIssues: 200})
    .then((report) => { process.stdout.write(JSON.stringify(report)); })
    .catch((error) => { console.error('validation failed: ' + error); process.exit(4); });
