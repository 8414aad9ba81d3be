import { createReadStream, readFileSync } from 'node:fs';
import { createRequire } from 'node:module';
import { dirname, resolve } from 'node:path';
import { defaultClientConditions } from 'vite';

const onnxRuntimeDir = dirname(createRequire(import.meta.url).resolve('onnxruntime-web/wasm'));

/** onnxruntime-web's loader and WebAssembly, which its extern-wasm build fetches from `ort.env.wasm.wasmPaths`. */
const ONNX_RUNTIME_FILES = ['ort-wasm-simd-threaded.mjs', 'ort-wasm-simd-threaded.wasm'];

const contentTypes = { '.mjs': 'text/javascript', '.wasm': 'application/wasm' };

/**
 * Builds onnxruntime-web's wasm-only variant that fetches its loader and WebAssembly from `wasmPaths` (the
 * pages run every network on the WASM backend: the default build, WebGPU and WebNN as well, fetches a 28 MB
 * binary, this one 14 MB), and writes those two files to `ort/` in the build's folder (served there by `vite`
 * in dev mode too); the page points `ort.env.wasm.wasmPaths` at them. Apart from the bundle, the loader keeps
 * its own URL, which onnxruntime's WASM threads start their workers from (bundled, that URL would be the
 * page's code); a library build (the widget) would otherwise inline the WebAssembly as base64; and the
 * WebAssembly is compiled while it streams in, and cached apart from the scripts. Node (vitest) resolves
 * its own build.
 *
 * The networks run in a Web Worker (web/src/transfer/worker.js), whose bundle is built apart: its build takes
 * this plugin with `{files: false}` (the variant, not a second copy of the files).
 *
 * @param {{files?: boolean}} [options] - `files` (default true): write `ort/` (and serve it in dev mode).
 * @returns {import('vite').Plugin}
 */
export function onnxRuntimePlugin({ files = true } = {}) {
  return {
    name: 'exprgen-onnxruntime',
    config: () => ({
      resolve: {
        alias: [{ find: /^onnxruntime-web$/, replacement: 'onnxruntime-web/wasm' }],
        conditions: ['onnxruntime-web-use-extern-wasm', ...defaultClientConditions],
      },
    }),
    configureServer(server) {
      if (!files) return;
      server.middlewares.use('/ort', (request, response, next) => {
        const file = ONNX_RUNTIME_FILES.find((name) => new URL(request.url, 'http://dev').pathname === `/${name}`);
        if (!file) {
          next();
          return;
        }
        response.setHeader('Content-Type', contentTypes[file.slice(file.lastIndexOf('.'))]);
        createReadStream(resolve(onnxRuntimeDir, file)).pipe(response);
      });
    },
    generateBundle() {
      if (!files) return;
      for (const file of ONNX_RUNTIME_FILES) {
        this.emitFile({ type: 'asset', fileName: `ort/${file}`, source: readFileSync(resolve(onnxRuntimeDir, file)) });
      }
    },
  };
}
