"""The expression sheet: three animator-style prototype poses per class, written in action units.

From the FACS prototypes in ../shared/design/expressions.md: variant 1 is faint, 2 clear, 3 full. The cues
that separate the confused pairs are exaggerated on purpose: fear stretches the lips and knits the brows
where surprise stays relaxed; disgust wrinkles the nose and lifts the upper lip where anger works the brows
and the glare; sadness keeps its inner brows up even when faint, so it does not read as neutral.

Disgust lowers no brow of its own (no AU4) and does not glare (no AU7), as the design's prototype (9 + 15 + 16
or 10): with them, the unseen Bolt's square brow bars made his disgust read as anger to an SCNN that had
never seen him (72 of his 286 disgust images; without them, 38). AU9 still draws the inner brows down a
little, as the nose wrinkler does on a human face.
"""



def both(**aus: float) -> dict[str, float]:
    """Apply each bilateral action unit on both sides: both(AU1=0.5) -> AU1_L, AU1_R."""
    out = {}
    for au, value in aus.items():
        if au in {"AU18", "AU24", "AU16", "AU17", "AU26"}:
            out[au] = value
        else:
            out[f"{au}_L"] = value
            out[f"{au}_R"] = value
    return out


def pose(intensity: float, actions: dict[str, float]) -> dict:
    return {"intensity": intensity, "actions": actions}


PROTOTYPES: dict[str, list[dict]] = {
    "anger": [
        pose(0.35, both(AU4=0.75, AU7=0.5, AU24=0.5)),
        pose(0.65, both(AU4=0.95, AU5=0.3, AU7=0.6, AU24=0.8, AU9=0.15)),
        pose(1.0, both(AU4=1.0, AU5=0.45, AU7=0.6, AU10=0.65, AU20=0.35, AU26=0.45, AU9=0.25)),
    ],
    "disgust": [
        pose(0.35, {**both(AU9=0.6, AU15=0.3), "AU10_L": 0.7, "AU10_R": 0.45}),
        pose(0.65, {**both(AU15=0.5, AU17=0.4), "AU9_L": 0.9, "AU9_R": 0.7, "AU10_L": 0.9, "AU10_R": 0.6}),
        pose(1.0, {**both(AU9=1.0, AU15=0.6, AU16=0.4, AU26=0.12), "AU10_L": 1.0, "AU10_R": 0.7}),
    ],
    "fear": [
        pose(0.35, both(AU1=0.85, AU2=0.5, AU4=0.5, AU5=0.85, AU20=0.75, AU26=0.2)),
        pose(0.65, both(AU1=0.9, AU2=0.55, AU4=0.55, AU5=0.9, AU20=0.85, AU26=0.35)),
        pose(1.0, both(AU1=1.0, AU2=0.6, AU4=0.6, AU5=1.0, AU20=1.0, AU26=0.5, AU16=0.35)),
    ],
    "joy": [
        pose(0.35, both(AU12=0.7, AU6=0.55)),
        pose(0.65, both(AU12=0.9, AU6=0.8, AU26=0.2)),
        pose(1.0, both(AU12=1.0, AU6=1.0, AU26=0.5, AU10=0.25)),
    ],
    "neutral": [
        pose(0.0, {}),
        pose(0.1, both(AU43=0.15)),
        pose(0.2, both(AU43=0.08, AU24=0.12, AU26=0.05)),
    ],
    "sadness": [
        pose(0.35, both(AU1=0.95, AU4=0.4, AU15=0.75, AU17=0.4, AU43=0.15)),
        pose(0.65, both(AU1=1.0, AU4=0.45, AU15=0.9, AU17=0.55, AU43=0.25)),
        pose(1.0, both(AU1=1.0, AU4=0.5, AU15=1.0, AU17=0.7, AU43=0.35, AU20=0.2)),
    ],
    "surprise": [
        pose(0.35, both(AU1=0.65, AU2=0.65, AU5=0.6, AU26=0.4)),
        pose(0.65, both(AU1=0.85, AU2=0.85, AU5=0.8, AU26=0.7)),
        pose(1.0, both(AU1=1.0, AU2=1.0, AU5=1.0, AU26=0.95)),
    ],
}
