// Validate glTF / GLB files with the Khronos glTF-Validator (npm gltf-validator) and print one JSON
// report per file on stdout: {"file", "errors", "warnings", "infos", "messages": [{code, severity, message, pointer}]}
// Usage: node player/tools/gltf_validate.cjs FILE...
'use strict';
const fs = require('fs');
const path = require('path');
const validator = require('gltf-validator');

async function main(files) {
  for (const file of files) {
    const data = new Uint8Array(fs.readFileSync(file));
    const report = await validator.validateBytes(data, {
      uri: path.basename(file),
      maxIssues: 200,
      externalResourceFunction: (uri) => Promise.reject(new Error(`external resource ${uri}`)),
    });
    const sev = ['error', 'warning', 'info', 'hint'];
    const messages = report.issues.messages.map((m) => ({
      code: m.code, severity: sev[m.severity], message: m.message, pointer: m.pointer,
    }));
    console.log(JSON.stringify({
      file, errors: report.issues.numErrors, warnings: report.issues.numWarnings,
      infos: report.issues.numInfos, hints: report.issues.numHints, messages,
      extensionsUsed: report.info ? report.info.extensionsUsed || [] : [],
    }));
  }
}

main(process.argv.slice(2)).catch((e) => { console.error(String(e)); process.exit(1); });
