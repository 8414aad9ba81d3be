import { readFileSync } from 'node:fs';
import Ajv2020 from 'ajv/dist/2020.js';
import standaloneCode from 'ajv/dist/standalone/index.js';

const MODULE_ID = 'virtual:exprgen-manifest-validator';
const SCHEMA = new URL('../../core/exprgen_core/manifest.schema.json', import.meta.url);

/**
 * `import validate from 'virtual:exprgen-manifest-validator'`: the manifest's JSON Schema
 * (core/exprgen_core/manifest.schema.json) compiled to plain JavaScript when the app is built (Ajv's
 * standalone code), so the pages validate manifests without compiling code at run time: their
 * Content-Security-Policy has no 'unsafe-eval', nor may the pages of other sites that load the widget.
 * `validate(json)` returns whether it is valid and leaves the first error in `validate.errors`.
 *
 * @returns {import('vite').Plugin}
 */
export function manifestValidatorPlugin() {
  const resolved = `\0${MODULE_ID}`;
  return {
    name: 'exprgen-manifest-validator',
    resolveId(id) {
      return id === MODULE_ID ? resolved : null;
    },
    load(id) {
      if (id !== resolved) return null;
      this.addWatchFile(SCHEMA.pathname);
      const ajv = new Ajv2020({ allErrors: false, code: { source: true, esm: true } });
      const code = standaloneCode(ajv, ajv.compile(JSON.parse(readFileSync(SCHEMA, 'utf8'))));
      // Ajv's code requires its string-length helper (CommonJS) even as ESM: the same count, of code points, here.
      const helper = 'require("ajv/dist/runtime/ucs2length").default';
      return `${code.replaceAll(helper, 'codePoints')}\nfunction codePoints(text) { return [...text].length; }\n`;
    },
  };
}
