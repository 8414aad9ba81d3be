import { readFileSync } from 'node:fs';
import { join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { compressed, isCompressible, writeAtomically } from './precompress.js';

/** Earlier results, by content hash (see precompress.js): node_modules goes when the packages change. */
const CACHE_DIR = resolve(fileURLToPath(new URL('../../node_modules/.cache/exprgen-precompress', import.meta.url)));

/**
 * Writes `NAME.br` (brotli, quality 11; 9 above 1 MiB) and `NAME.gz` (gzip, level 9) beside every compressible
 * file the build writes (precompress.js says which), each only where it is smaller. The server sends the one the
 * request's Accept-Encoding prefers (exprgen_server/static.py); compressing at build time lets it use the
 * slowest, smallest settings and spend nothing per request.
 *
 * @param {{cacheDir?: string}} [options] - Where earlier results are kept (tests give a folder of their own).
 * @returns {import('vite').Plugin}
 */
export function precompressPlugin({ cacheDir = CACHE_DIR } = {}) {
  return {
    name: 'exprgen-precompress',
    apply: 'build',
    writeBundle(options, bundle) {
      for (const fileName of Object.keys(bundle)) {
        if (!isCompressible(fileName)) continue;
        const path = join(options.dir, fileName);
        for (const [suffix, bytes] of Object.entries(compressed(readFileSync(path), cacheDir))) {
          writeAtomically(`${path}${suffix}`, bytes);
        }
      }
    },
  };
}
