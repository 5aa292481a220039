// Validate glTF/GLB files with the Khronos glTF-Validator; prints one JSON report per file.
// Usage: node validate_gltf.mjs FILE...
import { readFile } from "node:fs/promises";
import { createRequire } from "node:module";
const require = createRequire(import.meta.url);
const validator = require("gltf-validator");
for (const path of process.argv.slice(2)) {
  const data = new Uint8Array(await readFile(path));
  const report = await validator.validateBytes(data, { uri: path, maxIssues: 200, format: "glb" });
  console.log(JSON.stringify(report));
}
