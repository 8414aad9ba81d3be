// The tracking of web/src/face/FaceTracker.js, without networks: when the detector runs again, and the region
// a frame's landmarks give the next. FacePipeline.detectForVideo on real frames is in face.test.js.
import { describe, expect, it } from 'vitest';

import { FaceTracker, RIGID_LANDMARKS } from '../../web/src/face/FaceTracker.js';

const detection = { box: [100, 80, 200, 180], score: 0.9, keypoints: [[130, 110], [170, 110], [150, 130], [150, 155], [105, 120], [195, 120]] };

/** 468 landmarks spread over the box, each index at its own place, through `map` (a head movement). */
function landmarks(map = ([x, y]) => [x, y]) {
  return Array.from({ length: 468 }, (_, i) => [...map([100 + (i % 22) * 4.5, 80 + Math.floor(i / 22) * 4.5]), 0]);
}

describe('FaceTracker', () => {
  it('asks for the detector until a track starts, then gives the detection itself for a still face', () => {
    const tracker = new FaceTracker();
    expect(tracker.region()).toBe(null);
    expect(tracker.detected(detection, landmarks(), 2)).toBe(detection);
    expect(tracker.faces).toBe(2);
    expect(tracker.region()).toBe(detection);
    const still = tracker.tracked(landmarks(), 0.99);
    still.box.forEach((value, i) => expect(value).toBeCloseTo(detection.box[i], 9));
    still.keypoints.flat().forEach((value, i) => expect(value).toBeCloseTo(detection.keypoints.flat()[i], 9));
    expect(still.score).toBe(detection.score);
  });

  it('moves the region with the head: shifted, turned and nearer, from the rigid landmarks alone', () => {
    const tracker = new FaceTracker();
    tracker.detected(detection, landmarks());
    const [cos, sin] = [1.2 * Math.cos(0.1), 1.2 * Math.sin(0.1)];
    const head = ([x, y]) => [cos * x - sin * y + 30, sin * x + cos * y - 12];
    // An open mouth moves other landmarks: the rigid ones alone say where the head went.
    const moved = landmarks(head).map((point, i) => (RIGID_LANDMARKS.includes(i) ? point : [point[0], point[1] + 25, 0]));
    const region = tracker.tracked(moved, 0.9);
    region.keypoints.forEach((point, k) => {
      const expected = head(detection.keypoints[k]);
      expect(point[0]).toBeCloseTo(expected[0], 6);
      expect(point[1]).toBeCloseTo(expected[1], 6);
    });
    const [centreX, centreY] = head([150, 130]);
    expect((region.box[0] + region.box[2]) / 2).toBeCloseTo(centreX, 6);
    expect((region.box[1] + region.box[3]) / 2).toBeCloseTo(centreY, 6);
    expect(region.box[2] - region.box[0]).toBeCloseTo(120, 6);
    expect(tracker.region()).toBe(region);
  });

  it('runs the detector again every redetectEvery frames, and when the face is lost', () => {
    const tracker = new FaceTracker({ redetectEvery: 3 });
    tracker.detected(detection, landmarks());
    for (let frame = 0; frame < 3; frame += 1) {
      expect(tracker.region()).not.toBe(null);
      tracker.tracked(landmarks(), 0.9);
    }
    expect(tracker.region()).toBe(null);
    tracker.detected(detection, landmarks());
    expect(tracker.region()).not.toBe(null);
    // The face mesh no longer sees a face in the region: the track ends, the detector runs.
    expect(tracker.tracked(landmarks(), 0.2)).toBe(null);
    expect(tracker.region()).toBe(null);
    expect(() => tracker.tracked(landmarks(), 0.9)).toThrow('FaceTracker: tracked() before detected()');
    tracker.detected(detection, landmarks());
    tracker.reset();
    expect(tracker.region()).toBe(null);
    expect(tracker.faces).toBe(0);
  });

  it('refuses options it does not know or cannot use', () => {
    expect(() => new FaceTracker({ every: 3 })).toThrow('FaceTracker: unknown option every');
    expect(() => new FaceTracker({ redetectEvery: 0 })).toThrow('redetectEvery must be an integer of at least 1');
    expect(() => new FaceTracker({ minPresence: 1 })).toThrow('minPresence must be in [0, 1)');
    expect(new FaceTracker().options).toEqual({ redetectEvery: 30, minPresence: 0.5 });
  });

  it('follows a snapshot elsewhere (a worker) and adopts its track back, unless reset meanwhile', () => {
    const tracker = new FaceTracker({ redetectEvery: 5 });
    tracker.detected(detection, landmarks(), 2);
    const from = structuredClone(tracker.snapshot());
    const elsewhere = FaceTracker.fromSnapshot(from);
    expect(elsewhere.options).toEqual({ redetectEvery: 5, minPresence: 0.5 });
    expect(elsewhere.faces).toBe(2);
    const moved = elsewhere.tracked(landmarks(([x, y]) => [x + 10, y]), 0.99);
    expect(tracker.adopt(structuredClone(elsewhere.snapshot()), from)).toBe(true);
    expect(tracker.region().box).toEqual(moved.box);
    expect(tracker.faces).toBe(2);

    // A new source reset the track while a frame was read: the reset stands.
    const next = structuredClone(tracker.snapshot());
    const worker = FaceTracker.fromSnapshot(next);
    worker.tracked(landmarks(([x, y]) => [x + 20, y]), 0.99);
    tracker.reset();
    expect(tracker.adopt(structuredClone(worker.snapshot()), next)).toBe(false);
    expect(tracker.region()).toBe(null);
    // So does a snapshot older than the last adopted one.
    expect(tracker.adopt(structuredClone(worker.snapshot()), from)).toBe(false);
  });
});
