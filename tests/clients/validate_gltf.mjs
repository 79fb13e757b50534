// Validate one glTF/GLB file with the Khronos glTF-Validator; print its JSON report on stdout.
// Usage: node validate_gltf.mjs FILE.glb
import { readFile } from "node:fs/promises";
import validator from "gltf-validator";

const file = process.argv[2];
const bytes = new Uint8Array(await readFile(file));
const report = await validator.validateBytes(bytes, { maxIssues: 500, format: file.endsWith(".glb") ? "glb" : "gltf" });
process.stdout.write(JSON.stringify(report));
