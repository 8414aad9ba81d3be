// The headless face follower (web/src/face/FaceFollower.js) that the viewer's photo panel and the widget
// show: one source at a time, superseded reads resolve to nothing, readings without a face say so. The camera
// and videos need a browser: tests/e2e has them through both displays.
import { describe, expect, it } from 'vitest';

import { FaceFollower } from '../../web/src/face/FaceFollower.js';

const pixels = (value) => ({ data: new Uint8ClampedArray(4 * 4 * 4).fill(value), width: 4, height: 4 });

/** Networks that read a face in every picture but the black ones, each read waiting for `hold` if given. */
function fakeNetworks({ hold = null, fail = null } = {}) {
  const calls = [];
  const photos = {
    async read(image, { expressiveness }) {
      calls.push({ value: image.data[0], expressiveness });
      if (hold) await hold;
      if (fail) throw fail;
      if (image.data[0] === 0) return null;
      return {
        face: { box: [0, 0, 4, 4], score: 0.9, count: 1, crop: 'crop', landmarks: 'landmarks', timings: { detect: 2 } },
        expression: { joy: 0.8, neutral: 0.2 },
        rigs: { mira: { smile: image.data[0] / 255 * expressiveness } },
      };
    },
    async transfer({ crop, landmarks }, { expressiveness }) {
      return { rigs: { mira: { smile: expressiveness, from: `${crop}+${landmarks}` } } };
    },
  };
  return { photos, calls, networks: async () => photos };
}

describe('FaceFollower', () => {
  it('reads a photo: its face, expression and rigs, at the expressiveness asked for with the networks', async () => {
    const { photos, calls, networks } = fakeNetworks();
    const seen = [];
    const follower = new FaceFollower({ networks, expressiveness: (given) => { seen.push(given); return 2; } });
    const reading = await follower.detect(pixels(51));
    expect(reading.source).toBe('photo');
    expect(reading.time).toBe(0);
    expect(reading.face.box).toEqual([0, 0, 4, 4]);
    expect(reading.expression.joy).toBe(0.8);
    expect(reading.rigs.mira.smile).toBeCloseTo(0.4, 12);
    expect(calls).toEqual([{ value: 51, expressiveness: 2 }]);
    expect(seen).toEqual([photos]);
    // The stages' milliseconds, the picture's reading into pixels among them.
    expect(reading.timings.detect).toBe(2);
    expect(reading.timings.decode).toBeGreaterThanOrEqual(0);
    expect(follower.live).toBe(null);
  });

  it('says when a photo has no face', async () => {
    const reading = await new FaceFollower(fakeNetworks()).detect(pixels(0));
    expect(reading).toMatchObject({ source: 'photo', face: null, expression: null, rigs: null });
  });

  it('gives a photo file to the networks as it is, and shows the pixels they decoded', async () => {
    const given = [];
    const decoded = pixels(51);
    const photos = {
      async read(picture) {
        given.push(picture);
        if (picture.size === 0) return null;
        const face = { box: [0, 0, 4, 4], score: 0.9, count: 1, timings: { decode: 7, detect: 2 } };
        return { face, expression: { joy: 1 }, rigs: { mira: { smile: 1 } }, pixels: decoded };
      },
    };
    const follower = new FaceFollower({ networks: async () => photos });
    const file = new Blob([new Uint8Array([1, 2, 3])], { type: 'image/png' });
    const reading = await follower.detect(Promise.resolve(file));
    expect(given).toEqual([file]);
    expect(reading.pixels).toBe(decoded);
    expect(reading.timings.decode).toBe(7);
    const faceless = await follower.detect(new Blob([], { type: 'image/png' }));
    expect(faceless).toMatchObject({ source: 'photo', pixels: null, face: null });
  });

  it('takes a promise of a picture (one being fetched)', async () => {
    const reading = await new FaceFollower(fakeNetworks()).detect(Promise.resolve(pixels(255)));
    expect(reading.rigs.mira.smile).toBe(1);
  });

  it('resolves a read that a later one superseded to null, even when it fails', async () => {
    let release;
    const hold = new Promise((resolve) => { release = resolve; });
    const slow = fakeNetworks({ hold, fail: new Error('the networks broke') });
    const follower = new FaceFollower({ networks: slow.networks });
    const first = follower.detect(pixels(10));
    follower.stop();
    release();
    await expect(first).resolves.toBe(null);
    await expect(follower.detect(pixels(10))).rejects.toThrow('the networks broke');
  });

  it('resolves an earlier photo to null once a later one is asked for, and the later to its reading', async () => {
    let release;
    const hold = new Promise((resolve) => { release = resolve; });
    const follower = new FaceFollower(fakeNetworks({ hold }));
    const first = follower.detect(pixels(10));
    const second = follower.detect(pixels(20));
    release();
    await expect(first).resolves.toBe(null);
    expect((await second).rigs.mira.smile).toBeCloseTo(20 / 255, 12);
  });

  it('fails a read whose pixels cannot be read, or whose expressiveness is refused, with their message', async () => {
    const follower = new FaceFollower({
      ...fakeNetworks(),
      expressiveness: () => { throw new Error('expressiveness must be a number from 0 to 2'); },
    });
    await expect(follower.detect(pixels(10))).rejects.toThrow('expressiveness must be a number from 0 to 2');
    await expect(new FaceFollower(fakeNetworks()).detect({ data: new Uint8Array(3), width: 4, height: 4 }))
      .rejects.toThrow('pixels: 4x4 RGBA needs 64 bytes, not 3');
  });

  it('transfers a photo\'s face again at the expressiveness of now', async () => {
    let strength = 1;
    const follower = new FaceFollower({ ...fakeNetworks(), expressiveness: () => strength });
    const reading = await follower.detect(pixels(10));
    strength = 0.5;
    expect(await follower.transferAgain(reading)).toEqual({ mira: { smile: 0.5, from: 'crop+landmarks' } });
  });

  it('needs its networks, and reads nothing after close()', async () => {
    expect(() => new FaceFollower({})).toThrow('FaceFollower: give `networks`');
    const follower = new FaceFollower(fakeNetworks());
    follower.close();
    await expect(follower.detect(pixels(10))).rejects.toThrow('FaceFollower: a read after close()');
  });
});
