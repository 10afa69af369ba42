// Validate a glTF file with the Khronos glTF validator (npm gltf-validator) and print its
// JSON report on stdout. Usage: node validate.js VALIDATOR_DIR FILE.glb
const fs = require("fs");
const validator = require(process.argv[2]);
const bytes = new Uint8Array(fs.readFileSync(process.argv[3]));
validator.validateBytes(bytes, { uri: process.argv[3], maxIssues: 200 })
    .then((report) => { process.stdout.write(JSON.stringify(report)); })
    .catch((error) => { process.stderr.write(String(error)); process.exit(1); });
