import { resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { defineConfig } from 'vite';

const webDir = fileURLToPath(new URL('.', import.meta.url));

/**
 * The embeddable widget, `<exprgen-character>`, as one self-contained ES module at a stable URL
 * (web/dist/embed/exprgen-character.js, served at /embed/ with CORS): other people's pages load it with a
 * script tag, so its name carries no content hash and it imports no chunk of the app's build. Built after
 * web/vite.config.js, which empties web/dist.
 */
export default defineConfig({
  root: webDir,
  publicDir: false,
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
