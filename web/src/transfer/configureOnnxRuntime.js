import * as ort from 'onnxruntime-web';

/**
 * Sets up onnxruntime-web for a page's networks, before the first session: where its loader and WebAssembly
 * are (the builds put them in `ort/`, web/build/onnxRuntimePlugin.js) and how many WASM threads it runs.
 *
 * One thread, even on a cross-origin isolated page (the server's own, which may share memory with workers):
 * on this project's 2-core machine, two threads read the camera no faster (5.8 frames a second against 6.0 on
 * one, with one character) and made the networks slower while the page rendered all four characters (face
 * mesh 77 ms against 37, transfer 52 against 29; `benchmarks/browser_transfer.mjs`, 2026-12-24): the
 * networks are small, and the page's own work wants the other core.
 *
 * @param {string|URL} wasmPaths - The folder of `ort-wasm-simd-threaded.mjs` and `.wasm`, ending in `/`.
 */
export function configureOnnxRuntime(wasmPaths) {
  ort.env.wasm.wasmPaths = new URL(wasmPaths).href;
  ort.env.wasm.numThreads = 1;
}
