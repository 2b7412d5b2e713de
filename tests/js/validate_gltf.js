// Validate a .glb with the Khronos glTF-Validator; print its counts and messages as JSON.
//   node validate_gltf.js FILE.glb
// gltf-validator is found through NODE_PATH (the tests point it at .tools/node_modules).
const fs = require("fs");
const validator = require("gltf-validator");

const data = new Uint8Array(fs.readFileSync(process.argv[2]));
validator
  .validateBytes(data, { maxIssues: 200 })
  .then((report) => {
    const issues = report.issues;
    console.log(
      JSON.stringify({
        errors: issues.numErrors,
        warnings: issues.numWarnings,
        infos: issues.numInfos,
        hints: issues.numHints,
        messages: issues.messages,
      })
    );
  })
  .catch((error) => {
    console.error(String(error));
    process.exit(2);
  });
