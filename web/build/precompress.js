// Node built-ins only: scripts/setup.mjs imports this before node_modules exists.
import { createHash } from 'node:crypto';
import { existsSync, mkdirSync, readFileSync, renameSync, writeFileSync } from 'node:fs';
import { extname, join } from 'node:path';
import { brotliCompressSync, constants, gzipSync } from 'node:zlib';

/**
 * The types worth compressing: text, WebAssembly and the binary formats whose bytes are not compressed
 * already (glTF's buffers, ONNX's weights). PNG, JPEG, WebP, WOFF2 and KTX2 are, and are left alone.
 */
export const COMPRESSIBLE = new Set([
  '.html', '.js', '.mjs', '.css', '.json', '.map', '.jsonl', '.txt', '.svg', '.wasm', '.onnx', '.bin', '.glb',
  '.gltf', '.vrm', '.ico',
]);

/**
 * Files above this size get brotli quality 9, not 11: on onnxruntime's 14 MB WebAssembly quality 11 took 35 s
 * here (2.36 MB) and 9 took 2.6 s (2.69 MB), a fresh clone's every `npm start` and `npm test` paying the
 * difference; below it quality 11 takes under 3 s.
 */
const LARGE_FILE_BYTES = 1024 * 1024;

/** The encoded files' suffixes, as the server's exprgen_server/encodings.py reads them. */
export const ENCODINGS = {
  '.br': (bytes) => brotliCompressSync(bytes, {
    params: {
      [constants.BROTLI_PARAM_QUALITY]: bytes.length > LARGE_FILE_BYTES ? 9 : 11,
      [constants.BROTLI_PARAM_SIZE_HINT]: bytes.length,
    },
  }),
  '.gz': (bytes) => gzipSync(bytes, { level: 9 }),
};

/** Whether a file's name says it is worth compressing. */
export function isCompressible(name) {
  return COMPRESSIBLE.has(extname(name).toLowerCase());
}

/**
 * The compressed variants of `bytes` that are smaller than it, by suffix. Brotli takes seconds on the large
 * files (onnxruntime's 14 MB WebAssembly: 2.6 s at quality 9), so each result is kept in `cacheDir` under
 * the hash of what it was made from, smaller or not: a rebuild compresses only what changed, and the same
 * file written twice (the app's and the widget's copy of onnxruntime) once.
 *
 * @param {Buffer} bytes
 * @param {string} cacheDir - A folder of earlier results (made if missing).
 * @returns {Object<string, Buffer>}
 */
export function compressed(bytes, cacheDir) {
  const hash = contentHash(bytes);
  const variants = {};
  for (const [suffix, encode] of Object.entries(ENCODINGS)) {
    const cached = join(cacheDir, `${hash}${suffix}`);
    let encoded;
    if (existsSync(cached)) {
      encoded = readFileSync(cached);
    } else {
      encoded = encode(bytes);
      mkdirSync(cacheDir, { recursive: true });
      writeAtomically(cached, encoded);
    }
    if (encoded.length < bytes.length) variants[suffix] = encoded;
  }
  return variants;
}

/**
 * The key the server finds a file's variants by in an encoded folder: the first 32 hex digits of its
 * SHA-256, as its ETag (exprgen_server/static.py).
 */
export function contentHash(bytes) {
  return createHash('sha256').update(bytes).digest('hex').slice(0, 32);
}

/** Written beside, then renamed: a build stopped midway leaves no truncated file to be served or reused. */
export function writeAtomically(path, bytes) {
  const partial = `${path}.${process.pid}.partial`;
  writeFileSync(partial, bytes);
  renameSync(partial, path);
}

