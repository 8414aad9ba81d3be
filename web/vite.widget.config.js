import { readFileSync } from 'node:fs';
import { createRequire } from 'node:module';
import { dirname, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { defaultClientConditions, defineConfig } from 'vite';
import { manifestValidatorPlugin } from './build/manifestValidatorPlugin.js';
import { precompressPlugin } from './build/precompressPlugin.js';

const webDir = fileURLToPath(new URL('.', import.meta.url));
const onnxRuntimeDir = dirname(createRequire(import.meta.url).resolve('onnxruntime-web/wasm'));

/** onnxruntime-web's loader and WebAssembly, which its extern-wasm build fetches from `ort.env.wasm.wasmPaths`. */
const ONNX_RUNTIME_FILES = ['ort-wasm-simd-threaded.mjs', 'ort-wasm-simd-threaded.wasm'];

/**
 * Puts onnxruntime-web's runtime files beside the widget, at embed/ort/ (web/src/embed/loadPhotoTransfer.js
 * points `wasmPaths` there). A library build would inline the 14 MB WebAssembly into the script as base64;
 * fetched as its own file it is compiled while it streams in, and cached apart from the script.
 */
function emitOnnxRuntime() {
  return {
    name: 'exprgen-emit-onnxruntime',
    generateBundle() {
      for (const file of ONNX_RUNTIME_FILES) {
        this.emitFile({ type: 'asset', fileName: `ort/${file}`, source: readFileSync(resolve(onnxRuntimeDir, file)) });
      }
    },
  };
}

/**
 * The embeddable widget, `<exprgen-character>`, as an ES module at a stable URL (web/dist/embed/
 * exprgen-character.js, served at /embed/ with CORS): other people's pages load it with a script tag, so its
 * name carries no content hash and it imports no chunk of the app's build. What reads pictures of faces
 * (onnxruntime-web and the networks' code) is a chunk of its own, which it imports at the first picture.
 * Built after web/vite.config.js, which empties web/dist.
 */
export default defineConfig({
  root: webDir,
  publicDir: false,
  plugins: [emitOnnxRuntime(), manifestValidatorPlugin(), precompressPlugin()],
  resolve: {
    // onnxruntime-web's wasm-only build, as the app's, in its variant that fetches the WebAssembly from
    // `wasmPaths` instead of bundling it.
    alias: [{ find: /^onnxruntime-web$/, replacement: 'onnxruntime-web/wasm' }],
    conditions: ['onnxruntime-web-use-extern-wasm', ...defaultClientConditions],
  },
  build: {
    outDir: resolve(webDir, 'dist', 'embed'),
    emptyOutDir: true,
    // three.js is most of it: about 650 kB (165 kB gzipped).
    chunkSizeWarningLimit: 800,
    lib: {
      entry: resolve(webDir, 'src', 'embed', 'main.js'),
      formats: ['es'],
      fileName: () => 'exprgen-character.js',
    },
  },
});
