/**
 * Geometric features of a face, as training/exprgen/geometry/features.py defines them: brow height, eye
 * opening, mouth width and opening and the like, measured in the face's own frame (origin between the eye
 * centres, x towards the face's left eye, y up) and divided by the distance between the eye centres, so any
 * one pixel frame gives the same numbers. The transfer network follows them (its `geometry` input).
 */

/** The features geometricFeatures computes, in its order (Python's FEATURES). @type {string[]} */
export const FEATURES = [
  'brow_inner_height',
  'brow_outer_height',
  'brow_gap',
  'eye_opening',
  'mouth_width',
  'mouth_opening',
  'lip_corner_height',
  'upper_lip_raise',
  'jaw_drop',
];

/**
 * The geometric features of one face.
 *
 * @param {Object<string, number[]>} points - Landmark name (Python's LANDMARKS: `browInner_L`, `noseTip`, ...)
 *   to its `[x, y]` (or `[x, y, z]`) in image pixels, x right, y down.
 * @returns {number[]} One value per FEATURES entry, in that order.
 * @throws {Error} `geometry: ...` when a landmark is missing or the eye centres coincide.
 */
export function geometricFeatures(points) {
  const at = (name) => {
    const point = points[name];
    if (!point) throw new Error(`geometry: no ${name} landmark among the points given`);
    return point;
  };
  const middle = (a, b) => [(a[0] + b[0]) / 2, (a[1] + b[1]) / 2];
  const right = middle(at('eyeInner_R'), at('eyeOuter_R'));
  const left = middle(at('eyeInner_L'), at('eyeOuter_L'));
  const scale = Math.hypot(left[0] - right[0], left[1] - right[1]);
  if (scale < 1e-9) throw new Error('geometry: the eye centres coincide; these are no face\'s landmarks');
  const xAxis = [(left[0] - right[0]) / scale, (left[1] - right[1]) / scale];
  const yAxis = [xAxis[1], -xAxis[0]]; // x turned 90 degrees: up in a y-down image
  const origin = middle(right, left);
  /** A landmark in the face frame. */
  const frame = (name) => {
    const [x, y] = at(name);
    const centred = [(x - origin[0]) / scale, (y - origin[1]) / scale];
    return [centred[0] * xAxis[0] + centred[1] * xAxis[1], centred[0] * yAxis[0] + centred[1] * yAxis[1]];
  };
  const up = (name) => frame(name)[1];
  const distance = (a, b) => {
    const [p, q] = [frame(a), frame(b)];
    return Math.hypot(p[0] - q[0], p[1] - q[1]);
  };
  const innerLipsMiddle = (up('upperLipInner') + up('lowerLipInner')) / 2;
  const values = {
    brow_inner_height: (up('browInner_L') + up('browInner_R')) / 2,
    brow_outer_height: (up('browOuter_L') + up('browOuter_R')) / 2,
    brow_gap: distance('browInner_L', 'browInner_R'),
    eye_opening: (distance('upperLid_L', 'lowerLid_L') + distance('upperLid_R', 'lowerLid_R')) / 2,
    mouth_width: distance('mouthCorner_L', 'mouthCorner_R'),
    mouth_opening: distance('upperLipInner', 'lowerLipInner'),
    lip_corner_height: (up('mouthCorner_L') + up('mouthCorner_R')) / 2 - innerLipsMiddle,
    upper_lip_raise: -distance('noseTip', 'upperLipOuter'),
    jaw_drop: distance('noseTip', 'chin'),
  };
  return FEATURES.map((name) => values[name]);
}

/** The points whose mean is the mouth's centre (Python's MOUTH). */
const MOUTH = ['mouthCorner_L', 'mouthCorner_R', 'upperLipInner', 'lowerLipInner'];

/**
 * The six alignment keypoints of a face, as training/exprgen/geometry/features.py's alignment_keypoints makes
 * them from the same landmarks (a manifest character's rest keypoints are made so): the face's right and
 * left eye centres, the nose tip, the mouth's centre, and the outer eye corners for the ears, in the face
 * detector's keypoint order, what align.js's cropMatrix takes.
 *
 * @param {Object<string, number[]>} points - Landmark name to its `[x, y]` in image pixels.
 * @returns {number[][]} Six `[x, y]`.
 * @throws {Error} `geometry: ...` when a landmark is missing.
 */
export function alignmentKeypoints(points) {
  const at = (name) => {
    const point = points[name];
    if (!point) throw new Error(`geometry: no ${name} landmark among the points given`);
    return [point[0], point[1]];
  };
  const mean = (names) => [0, 1].map((axis) => names.reduce((sum, name) => sum + at(name)[axis], 0) / names.length);
  return [mean(['eyeInner_R', 'eyeOuter_R']), mean(['eyeInner_L', 'eyeOuter_L']), at('noseTip'), mean(MOUTH),
    at('eyeOuter_R'), at('eyeOuter_L')];
}
