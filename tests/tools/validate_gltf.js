// Validate a .glb with the Khronos glTF Validator (npm package gltf-validator).
// Usage: node validate_gltf.js FILE.glb  -> prints the report's issues as JSON.
const fs = require("fs");
const path = require("path");
const validator = require("gltf-validator");
const file = process.argv[2];
const data = new Uint8Array(fs.readFileSync(file));
validator
  .validateBytes(data, { uri: path.basename(file), maxIssues: 100 })
  .then((report) => {
    process.stdout.write(JSON.stringify(report.issues) + "\n");
  })
  .catch((err) => {
    process.stderr.write(String(err) + "\n");
    process.exit(3);
  });
