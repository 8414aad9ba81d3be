"""Named landmark vertices: the points geometric features are measured from, the same set on every face.

Each landmark is one vertex index into the `face` mesh; its position under a rig is the rest position plus
the weighted morph deltas, so features can be measured in 3D or through the viewer's camera.
"""

import numpy as np

from exprgen.characters.face import FaceBuilder, FaceModel, Region

LANDMARKS = (
    "browInner_L", "browMid_L", "browOuter_L", "browInner_R", "browMid_R", "browOuter_R",
    "upperLid_L", "lowerLid_L", "eyeInner_L", "eyeOuter_L",
    "upperLid_R", "lowerLid_R", "eyeInner_R", "eyeOuter_R",
    "cheek_L", "cheek_R", "noseTip",
    "mouthCorner_L", "mouthCorner_R", "upperLipInner", "lowerLipInner", "upperLipOuter", "lowerLipOuter",
    "chin",
)


def find_landmarks(model: FaceModel) -> dict[str, int]:
    face = model.face
    p, region, side = face.positions, face.labels["region"], face.labels["side"]
    beta, lip, mouth = face.labels["beta"], face.labels["lip"], face.labels["mouth"]
    skin = region == Region.SKIN
    out: dict[str, int] = {}

    def nearest(mask: np.ndarray, point: np.ndarray) -> int:
        index = np.nonzero(mask)[0]
        return int(index[np.argmin(np.sum((p[index] - point) ** 2, axis=1))])

    def lip_line_at(angle: float) -> int:
        ring = np.nonzero(skin & (mouth >= 0.999))[0]
        return int(ring[np.argmin(np.abs(np.angle(np.exp(1j * (beta[ring] - angle)))))])

    def lip_outer_at(angle: float) -> int:
        # The outermost ring still coloured as lip along the ray at `angle` (rings are stored in order).
        ray = np.nonzero(skin & (np.abs(np.angle(np.exp(1j * (np.nan_to_num(beta) - angle)))) < 1e-6))[0]
        return int(ray[lip[ray] >= 0.5][-1])

    columns = FaceBuilder.LID_COLUMNS
    corner = int(round((55.0 + 82.0) / 164.0 * (columns - 1)))  # lid column at +-55 degrees
    for name, s in (("L", 1), ("R", -1)):
        brow = np.nonzero((region == Region.BROW) & (side == s))[0]
        along = face.labels["along"][brow]
        for label, at in (("browInner", 0.0), ("browMid", 0.5), ("browOuter", 1.0)):
            ring = brow[np.abs(along - along[np.argmin(np.abs(along - at))]) < 1e-9]
            out[f"{label}_{name}"] = int(ring[np.argmax(p[ring, 2])])
        upper, lower = model.lids[("upper", s)], model.lids[("lower", s)]
        edge_row = columns  # row 1 of the lid grid: the outer edge
        out[f"upperLid_{name}"] = int(upper.indices[edge_row + columns // 2])
        out[f"lowerLid_{name}"] = int(lower.indices[edge_row + columns // 2])
        inner_col, outer_col = (columns - 1 - corner, corner) if s > 0 else (corner, columns - 1 - corner)
        out[f"eyeInner_{name}"] = int(lower.indices[edge_row + inner_col])
        out[f"eyeOuter_{name}"] = int(lower.indices[edge_row + outer_col])
        out[f"cheek_{name}"] = nearest(skin, model.anchors[f"cheek_{name}"])
    out["noseTip"] = nearest(skin & (np.abs(p[:, 0]) < 1e-6), model.anchors["nose_tip"])
    out["mouthCorner_L"] = lip_line_at(0.0)
    out["mouthCorner_R"] = lip_line_at(np.pi)
    out["upperLipInner"] = lip_line_at(np.pi / 2)
    out["lowerLipInner"] = lip_line_at(-np.pi / 2)
    out["upperLipOuter"] = lip_outer_at(np.pi / 2)
    out["lowerLipOuter"] = lip_outer_at(3 * np.pi / 2)
    out["chin"] = nearest(skin & (np.abs(p[:, 0]) < 1e-6), model.anchors["chin"])
    return {name: out[name] for name in LANDMARKS}
