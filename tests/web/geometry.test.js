// face/geometry.js on its own: what the features mean, whatever the photo's frame. Its agreement with Python
// on real landmarks is in transfer.test.js.
import { describe, expect, it } from 'vitest';

import { FEATURES, alignmentKeypoints, geometricFeatures } from '../../web/src/face/geometry.js';

// An upright face in image pixels (y down): eyes 60 px apart, brows above them, the mouth below.
const FACE = {
  browInner_L: [115, 80], browMid_L: [130, 75], browOuter_L: [145, 82],
  browInner_R: [85, 80], browMid_R: [70, 75], browOuter_R: [55, 82],
  upperLid_L: [130, 96], lowerLid_L: [130, 104], eyeInner_L: [118, 100], eyeOuter_L: [142, 100],
  upperLid_R: [70, 96], lowerLid_R: [70, 104], eyeInner_R: [82, 100], eyeOuter_R: [58, 100],
  cheek_L: [140, 130], cheek_R: [60, 130], noseTip: [100, 130],
  mouthCorner_L: [125, 160], mouthCorner_R: [75, 160],
  upperLipInner: [100, 158], lowerLipInner: [100, 164], upperLipOuter: [100, 150], lowerLipOuter: [100, 172],
  chin: [100, 200],
};

function moved(points, angle, scale, [dx, dy]) {
  const [c, s] = [Math.cos(angle), Math.sin(angle)];
  return Object.fromEntries(Object.entries(points).map(([name, [x, y]]) => [name,
    [scale * (c * x - s * y) + dx, scale * (s * x + c * y) + dy]]));
}

describe('geometricFeatures', () => {
  it('measures in eye distances, in the face\'s own frame', () => {
    const values = Object.fromEntries(FEATURES.map((name, k) => [name, geometricFeatures(FACE)[k]]));
    expect(values.brow_inner_height).toBeCloseTo(20 / 60, 12); // brows 20 px above the eye line
    expect(values.mouth_width).toBeCloseTo(50 / 60, 12);
    expect(values.mouth_opening).toBeCloseTo(6 / 60, 12);
    expect(values.lip_corner_height).toBeCloseTo(1 / 60, 12); // corners 1 px above the inner lips' middle
    expect(values.upper_lip_raise).toBeCloseTo(-20 / 60, 12);
  });

  it('gives the same features for a turned, scaled and shifted photo of the face', () => {
    const upright = geometricFeatures(FACE);
    const turned = geometricFeatures(moved(FACE, 0.4, 2.5, [300, -40]));
    turned.forEach((value, k) => expect(value).toBeCloseTo(upright[k], 9));
  });

  it('refuses points without a landmark it needs, naming it', () => {
    const { chin, ...withoutChin } = FACE;
    expect(chin).toBeDefined();
    expect(() => geometricFeatures(withoutChin)).toThrow('geometry: no chin landmark among the points given');
  });

  it('refuses points whose eye centres coincide', () => {
    const collapsed = { ...FACE, eyeInner_L: FACE.eyeInner_R, eyeOuter_L: FACE.eyeOuter_R };
    expect(() => geometricFeatures(collapsed)).toThrow('geometry: the eye centres coincide');
  });
});

describe('alignmentKeypoints', () => {
  it('gives the eye centres, nose tip, mouth centre and outer eye corners, in the detector\'s order', () => {
    // The face's right eye is on the image's left; the mouth's centre is the mean of its corners and inner lips.
    expect(alignmentKeypoints(FACE)).toEqual([[70, 100], [130, 100], [100, 130], [100, 160.5], [58, 100], [142, 100]]);
  });

  it('names a landmark it lacks', () => {
    const { noseTip, ...rest } = FACE;
    expect(noseTip).toBeDefined();
    expect(() => alignmentKeypoints(rest)).toThrow(/^geometry: no noseTip landmark among the points given$/);
  });
});

