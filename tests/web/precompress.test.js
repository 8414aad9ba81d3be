// The build's compressed siblings (web/build/precompressPlugin.js): a small vite build of a fixture page.
import { mkdtempSync, readdirSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { brotliDecompressSync, gunzipSync } from 'node:zlib';
import { build } from 'vite';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { precompressPlugin } from '../../web/build/precompressPlugin.js';

describe('precompressPlugin', () => {
  let folder;
  let dist;
  let cache;

  beforeAll(async () => {
    folder = mkdtempSync(join(tmpdir(), 'exprgen-precompress-'));
    dist = join(folder, 'dist');
    cache = join(folder, 'cache');
    writeFileSync(join(folder, 'index.html'),
      `<!doctype html><title>fixture</title>${'<p>words, words</p>'.repeat(50)}<script type="module" src="./main.js"></script>`);
    writeFileSync(join(folder, 'main.js'), [
      `document.title = ${JSON.stringify('a title '.repeat(100))};`,
      // An asset vite copies as it is: a picture (compressed already) and a tiny file (nothing smaller to make).
      "export const picture = new URL('./picture.png', import.meta.url);",
      "export const tiny = new URL('./tiny.json', import.meta.url);",
    ].join('\n'));
    writeFileSync(join(folder, 'picture.png'), Buffer.alloc(8192, 7));
    writeFileSync(join(folder, 'tiny.json'), '1');
    await build({
      root: folder,
      base: './',
      logLevel: 'silent',
      configFile: false,
      plugins: [precompressPlugin({ cacheDir: cache })],
      build: { outDir: dist, assetsInlineLimit: 0 },
    });
  }, 60_000);

  afterAll(() => rmSync(folder, { recursive: true, force: true }));

  const files = () => readdirSync(dist, { recursive: true }).map(String).sort();

  it('writes a brotli and a gzip sibling of the page and the script, each decoding to the file', () => {
    const script = files().find((name) => /^assets\/index-[\w-]+\.js$/.test(name));
    expect(script).toBeDefined();
    for (const name of ['index.html', script]) {
      const bytes = readFileSync(join(dist, name));
      const br = readFileSync(join(dist, `${name}.br`));
      const gz = readFileSync(join(dist, `${name}.gz`));
      expect(br.length).toBeLessThan(bytes.length);
      expect(gz.length).toBeLessThan(bytes.length);
      expect(brotliDecompressSync(br).equals(bytes)).toBe(true);
      expect(gunzipSync(gz).equals(bytes)).toBe(true);
    }
  });

  it('leaves pictures alone and writes no sibling that is not smaller', () => {
    const written = files();
    expect(written.some((name) => /\.png$/.test(name))).toBe(true);
    expect(written.filter((name) => /\.png\.(br|gz)$/.test(name))).toEqual([]);
    expect(written.some((name) => /tiny-[\w-]+\.json$/.test(name))).toBe(true);
    expect(written.filter((name) => /tiny-[\w-]+\.json\.(br|gz)$/.test(name))).toEqual([]);
  });

  it('keeps every result in its cache by content hash', () => {
    expect(readdirSync(cache).filter((name) => /^[0-9a-f]{32}\.(br|gz)$/.test(name)).length).toBeGreaterThanOrEqual(4);
  });
});
