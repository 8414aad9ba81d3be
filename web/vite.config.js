import { createReadStream, statSync } from 'node:fs';
import { extname, resolve, sep } from 'node:path';
import { fileURLToPath } from 'node:url';
import { defineConfig } from 'vite';
import { manifestValidatorPlugin } from './build/manifestValidatorPlugin.js';
import { onnxRuntimePlugin } from './build/onnxRuntimePlugin.js';
import { precompressPlugin } from './build/precompressPlugin.js';

const webDir = fileURLToPath(new URL('.', import.meta.url));
const modelsDir = resolve(webDir, '..', 'models');
const modelTypes = { '.json': 'application/json', '.glb': 'model/gltf-binary', '.onnx': 'application/octet-stream' };

/**
 * Serves ../models at /models in `vite` dev mode, as the FastAPI server does in production, so the app
 * runs against the models without copying them into the bundle.
 */
function serveModels() {
  return {
    name: 'exprgen-serve-models',
    configureServer(server) {
      server.middlewares.use('/models', (request, response, next) => {
        const path = resolve(modelsDir, `.${decodeURIComponent(new URL(request.url, 'http://dev').pathname)}`);
        const inside = path.startsWith(modelsDir + sep);
        const stats = inside ? statSync(path, { throwIfNoEntry: false }) : undefined;
        if (!stats?.isFile()) {
          next();
          return;
        }
        response.setHeader('Content-Type', modelTypes[extname(path)] ?? 'application/octet-stream');
        response.setHeader('Content-Length', stats.size);
        createReadStream(path).pipe(response);
      });
    },
  };
}

export default defineConfig({
  root: webDir,
  // Several pages, no SPA fallback: an unknown path is a 404, as on the server.
  appType: 'mpa',
  // Relative asset URLs: the built pages work wherever they are served from (the server's `/`, or the
  // renderer's fake origin).
  base: './',
  plugins: [serveModels(), onnxRuntimePlugin(), manifestValidatorPlugin(), precompressPlugin()],
  // The networks' worker: one self-contained ES module (a page of another origin starts the widget's from a
  // blob: URL, where no relative import resolves).
  worker: {
    format: 'es',
    plugins: () => [onnxRuntimePlugin({ files: false }), manifestValidatorPlugin()],
    rolldownOptions: { output: { codeSplitting: false } },
  },
  build: {
    outDir: resolve(webDir, 'dist'),
    emptyOutDir: true,
    // three.js is one chunk of about 620 kB (160 kB gzipped) that both pages need whole.
    chunkSizeWarningLimit: 700,
    rolldownOptions: {
      input: {
        index: resolve(webDir, 'index.html'),
        render: resolve(webDir, 'render.html'),
        rate: resolve(webDir, 'rate.html'),
        results: resolve(webDir, 'results.html'),
      },
    },
  },
});
