import * as ort from 'onnxruntime-web';

/**
 * Sets up onnxruntime-web for the networks' worker (TransferWorker, which the page's WorkerPhotoTransfer
 * starts), before the first session: where its loader and WebAssembly are (the builds put them in `ort/`,
 * web/build/onnxRuntimePlugin.js; the page gives their URL) and how many WASM threads it runs.
 *
 * One thread, even on a cross-origin isolated page (the server's own, which may share memory with workers):
 * on this project's 2-core machine, two threads read the camera no faster (5.8 frames a second against 6.0 on
 * one, with one character) and made the networks slower while the page rendered all four characters (face
 * mesh 77 ms against 37, transfer 52 against 29; `benchmarks/browser_transfer.mjs`, 2026-12-24): the
 * networks are small, and the page's own work wants the other core.
 *
 * Not onnxruntime's proxy worker (`ort.env.wasm.proxy`), which runs each network in a worker of its own
 * while the pre- and post-processing stays on the page: every network's result comes back through the
 * page's event loop, so each of a frame's two or three networks waits for the main thread between its
 * renders. Measured with it (onnxruntime-web in a chunk of its own, the proxy's script), in two A/B pairs back
 * to back, one character: the camera's face mesh 117 and 136 ms median against 19 and 63 on the main thread,
 * the transfer network 100 and 111 against 15 and 39, the camera 3.4 and 3.2 frames a second against 8.4
 * and 2.6, the main thread still in long tasks 892 to 901 ms a second against 963 to 1,067
 * (`benchmarks/browser_transfer.mjs --rounds 10 --seconds 5`, 2026-12-24, load 2 to 7; docs/face-pipeline.md).
 * The project's own worker runs the whole read of a picture instead, in one message each way.
 *
 * @param {string|URL} wasmPaths - The folder of `ort-wasm-simd-threaded.mjs` and `.wasm`, ending in `/`.
 */
export function configureOnnxRuntime(wasmPaths) {
  ort.env.wasm.wasmPaths = new URL(wasmPaths).href;
  ort.env.wasm.numThreads = 1;
}
