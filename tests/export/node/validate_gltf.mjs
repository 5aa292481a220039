// Validate glTF/GLB files with the Khronos glTF-Validator; prints one JSON report per file.
// Usage: node validate_gltf.mjs FILE...
// A .gltf is validated with its external resources (buffers, images) read beside it.
import { readFile } from "node:fs/promises";
import { createRequire } from "node:module";
import path from "node:path";
const require = createRequire(import.meta.url);
const validator = require("gltf-validator");
for (const file of process.argv.slice(2)) {
  const data = new Uint8Array(await readFile(file));
  const isGltf = file.toLowerCase().endsWith(".gltf");
  const options = { uri: file, maxIssues: 200, format: isGltf ? "gltf" : "glb" };
  if (isGltf) {
    options.externalResourceFunction = async (uri) =>
      new Uint8Array(await readFile(path.join(path.dirname(file), decodeURIComponent(uri))));
  }
  const report = await validator.validateBytes(data, options);
  console.log(JSON.stringify(report));
}
