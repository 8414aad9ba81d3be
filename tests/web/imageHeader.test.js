// The image header reader (web/src/face/imageHeader.js) on files Pillow writes in every format and variant it
// reads (PNG, baseline and progressive JPEG with metadata before the frame header, lossy, lossless and
// extended WebP, GIF), on a committed PNG, and on each of them cut short.
import { spawnSync } from 'node:child_process';
import { mkdtempSync, readFileSync, readdirSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { fileURLToPath } from 'node:url';

import { afterAll, beforeAll, describe, expect, it } from 'vitest';

import { declaredImageSize } from '../../web/src/face/imageHeader.js';

const ROOT = fileURLToPath(new URL('../..', import.meta.url));
// A width and height that differ, and that no format's field holds the other way round.
const WIDTH = 301;
const HEIGHT = 187;

// Each file is named for its variant; the ICC profile (100 kB) puts the JPEG's frame header past the first
// 64 KiB that the reader takes at once.
const WRITE_IMAGES = `
import sys
from PIL import Image
out = sys.argv[1]
image = Image.linear_gradient("L").resize((${WIDTH}, ${HEIGHT})).convert("RGB")
exif = Image.Exif()
exif[0x0112] = 6  # rotated: the declared size is the stored one
image.save(f"{out}/plain.png")
image.save(f"{out}/baseline.jpg", quality=80, exif=exif.tobytes())
image.save(f"{out}/progressive.jpg", quality=80, progressive=True)
image.save(f"{out}/icc.jpg", quality=80, icc_profile=bytes(100_000))
image.save(f"{out}/lossy.webp", quality=80)
image.save(f"{out}/lossless.webp", lossless=True)
image.convert("RGBA").save(f"{out}/extended.webp", quality=80, exif=exif.tobytes())
image.convert("P").save(f"{out}/plain.gif")
`;

let scratch;
const files = {};

beforeAll(() => {
  scratch = mkdtempSync(join(tmpdir(), 'exprgen-image-header-'));
  const python = join(ROOT, '.venv', 'bin', 'python');
  const result = spawnSync(python, ['-c', WRITE_IMAGES, scratch], { encoding: 'utf8', timeout: 60_000 });
  if (result.error || result.status !== 0) {
    throw new Error(`Pillow could not write the images (${result.error?.message ?? `exit ${result.status}`}): ${result.stderr}`);
  }
  for (const name of readdirSync(scratch)) files[name] = readFileSync(join(scratch, name));
});

afterAll(() => {
  if (scratch) rmSync(scratch, { recursive: true, force: true });
});

const blob = (bytes) => new Blob([bytes]);

describe('declaredImageSize', () => {
  it('reads the size of every format and variant', async () => {
    expect(Object.keys(files).sort()).toEqual([
      'baseline.jpg', 'extended.webp', 'icc.jpg', 'lossless.webp', 'lossy.webp', 'plain.gif', 'plain.png',
      'progressive.jpg',
    ]);
    // Each WebP variant is the chunk its name says.
    expect(files['lossy.webp'].toString('latin1', 12, 16)).toBe('VP8 ');
    expect(files['lossless.webp'].toString('latin1', 12, 16)).toBe('VP8L');
    expect(files['extended.webp'].toString('latin1', 12, 16)).toBe('VP8X');
    for (const [name, bytes] of Object.entries(files)) {
      expect(await declaredImageSize(blob(bytes)), name).toEqual({ width: WIDTH, height: HEIGHT });
    }
  });

  it('reads a committed PNG as its own header says', async () => {
    const bytes = readFileSync(join(ROOT, 'reports', 'avatars', 'faces-mira.png'));
    const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    const size = await declaredImageSize(blob(bytes));
    expect(size).toEqual({ width: view.getUint32(16), height: view.getUint32(20) });
    expect(size.width).toBeGreaterThan(100);
  });

  it('reads the size a bomb declares, from its header alone', async () => {
    const header = Buffer.alloc(33);
    Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a]).copy(header);
    header.writeUInt32BE(13, 8);
    header.write('IHDR', 12, 'latin1');
    header.writeUInt32BE(20_000, 16);
    header.writeUInt32BE(20_000, 20);
    expect(await declaredImageSize(blob(header))).toEqual({ width: 20_000, height: 20_000 });
  });

  it('gives null for a file cut short of its size, and the size from where it is whole', async () => {
    // The shortest part of each that declares the size: up to the end of its size field.
    const whole = {
      'plain.png': 24, 'plain.gif': 10, 'lossy.webp': 30, 'lossless.webp': 25, 'extended.webp': 30,
    };
    for (const [name, bytes] of Object.entries(files)) {
      // Every length up to 2 kB, then every 997th byte (past the JPEG's 100 kB profile).
      const lengths = Array.from({ length: Math.min(bytes.length, 2_000) }, (_, length) => length);
      for (let length = 2_000; length < bytes.length; length += 997) lengths.push(length);
      let first = null;
      for (const length of lengths) {
        const size = await declaredImageSize(blob(bytes.subarray(0, length)));
        if (first === null && size !== null) first = length;
        expect(size, `${name} cut at ${length}`).toEqual(first === null ? null : { width: WIDTH, height: HEIGHT });
      }
      if (name in whole) expect(first, name).toBe(whole[name]);
      else expect(first, name).toBeGreaterThan(name === 'icc.jpg' ? 100_000 : 20);
    }
  });

  it('gives null for another format, or a size of zero', async () => {
    expect(await declaredImageSize(blob(Buffer.from('BM not read here')))).toBeNull();
    const empty = Buffer.from(files['plain.png']);
    empty.writeUInt32BE(0, 16);
    expect(await declaredImageSize(blob(empty))).toBeNull();
  });
});
