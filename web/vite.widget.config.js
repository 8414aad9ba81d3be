import { resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { defineConfig } from 'vite';
import { manifestValidatorPlugin } from './build/manifestValidatorPlugin.js';
import { onnxRuntimePlugin } from './build/onnxRuntimePlugin.js';
import { precompressPlugin } from './build/precompressPlugin.js';

const webDir = fileURLToPath(new URL('.', import.meta.url));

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
  // Relative asset URLs (the networks' worker script): found beside the widget's own, whatever page loads it.
  base: './',
  plugins: [onnxRuntimePlugin(), manifestValidatorPlugin(), precompressPlugin()],
  // The networks' worker: one self-contained ES module (a page of another origin starts the widget's from a
  // blob: URL, where no relative import resolves).
  worker: {
    format: 'es',
    plugins: () => [onnxRuntimePlugin({ files: false }), manifestValidatorPlugin()],
    rolldownOptions: { output: { codeSplitting: false } },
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
