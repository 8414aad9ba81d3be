"""The four ExprGen characters: the primary, Mira, and three secondaries with rigs of their own.

Mira's controls are the facial actions one to one (FACS-like, left and right apart). The secondaries'
controls combine actions differently and carry other names and counts, so no parameter of theirs maps one
to one onto Mira's: that is the situation the paper's C-MLP exists for.
"""

from collections.abc import Callable
from dataclasses import dataclass, field

from exprgen.characters.accessories import Antennas, Fins, bust, ears, hair
from exprgen.characters.actions import ACTION_DESCRIPTIONS
from exprgen.characters.face import Bump, FaceSpec, HeadShape, Palette
from exprgen.characters.geometry import Part
from exprgen.characters.rig import Control, control


@dataclass
class Accessories:
    static: list[Part] = field(default_factory=list)
    moving: list[Part] = field(default_factory=list)
    actions: dict[str, Callable] = field(default_factory=dict)


@dataclass(frozen=True)
class Look:
    roughness: float
    metalness: float
    eye_roughness: float = 0.12


@dataclass(frozen=True)
class CharacterSpec:
    name: str
    title: str
    role: str  # "primary", "secondary" or "variant" (manifest.schema.json)
    description: str
    face: FaceSpec
    look: Look
    controls: tuple[Control, ...]
    accessories: Callable[[HeadShape], Accessories]
    pose_extras: dict[str, list[dict[str, float]]] = field(default_factory=dict)


def _both(au: str, weight: float = 1.0) -> dict[str, float]:
    return {f"{au}_L": weight, f"{au}_R": weight}


# --- Mira: the primary ----------------------------------------------------------------------------------
_MIRA_NAMES = {
    "AU1": ("browInnerUp", "brow"),
    "AU2": ("browOuterUp", "brow"),
    "AU4": ("browDown", "brow"),
    "AU5": ("eyeWide", "eye"),
    "AU43": ("eyeClose", "eye"),
    "AU7": ("eyeSquint", "eye"),
    "AU6": ("cheekRaise", "cheek"),
    "AU9": ("noseWrinkle", "nose"),
    "AU10": ("upperLipRaise", "mouth"),
    "AU12": ("lipCornerPull", "mouth"),
    "AU15": ("lipCornerDepress", "mouth"),
    "AU20": ("lipStretch", "mouth"),
}
_MIRA_CENTRAL = {
    "AU18": ("lipPucker", "mouth"),
    "AU24": ("lipPress", "mouth"),
    "AU16": ("lowerLipDepress", "mouth"),
    "AU17": ("chinRaise", "jaw"),
    "AU26": ("jawOpen", "jaw"),
}
_SIDE_WORDS = {"L": "character's left", "R": "character's right"}

MIRA_CONTROLS = tuple(
    [
        control(f"{name}_{side}", au, f"{ACTION_DESCRIPTIONS[au]}, {_SIDE_WORDS[side]}", region, **{f"{au}_{side}": 1.0})
        for au, (name, region) in _MIRA_NAMES.items()
        for side in ("L", "R")
    ]
    + [control(name, au, ACTION_DESCRIPTIONS[au], region, **{au: 1.0}) for au, (name, region) in _MIRA_CENTRAL.items()]
)


def _mira_accessories(shape: HeadShape) -> Accessories:
    return Accessories(
        static=[hair(shape, "#5b3421", hairline=0.68, bottom_front=-0.35, bottom_back=-0.55, thickness=0.1,
                     fringe=0.1)]
        + bust("#f0c2a2", "#3f6fb5", neck_radius=0.34),
    )


MIRA = CharacterSpec(
    name="mira",
    title="Mira",
    role="primary",
    description="Stylized young woman with large eyes; the primary character, with a FACS-like rig.",
    face=FaceSpec(
        palette=Palette(skin="#f2c5a6", lip="#c9636f", iris="#4f86c6", brow="#4a2a1a", lash="#2b1710"),
        head_radii=(0.98, 1.12, 0.98),
        jaw_narrowing=0.28,
        bumps=(
            Bump(0.0, -0.13, 0.09, 0.08, 0.085),  # nose tip
            Bump(0.0, 0.02, 0.05, 0.16, 0.03),  # nose bridge
            Bump(0.07, -0.17, 0.05, 0.05, 0.025, mirrored=True),  # nostril wings
            Bump(0.45, -0.22, 0.18, 0.14, 0.03, mirrored=True),  # cheeks
            Bump(0.0, -0.82, 0.16, 0.12, 0.03),  # chin
            Bump(0.32, 0.36, 0.22, 0.08, 0.02, mirrored=True),  # brow ridge
        ),
        mouth_pitch=-0.5,
        mouth_half_angle=0.34,
        eye_radius=0.24,
        eye_yaw=0.36,
        eye_pitch=0.1,
    ),
    look=Look(roughness=0.62, metalness=0.0),
    controls=MIRA_CONTROLS,
    accessories=_mira_accessories,
)


# --- Bruno: another human, a broader face and a coarser rig -----------------------------------------------
BRUNO_CONTROLS = (
    control("browsRaise", "AU1+AU2", "both brows up, outer ends most", "brow",
            **_both("AU1", 0.6), **_both("AU2", 1.0)),
    control("browsWorry", "AU1+AU4", "inner brows up and drawn together", "brow",
            **_both("AU1", 1.0), **_both("AU4", 0.35)),
    control("browsFurrow", "AU4+AU7", "brows down and together, lids tense", "brow",
            **_both("AU4", 1.0), **_both("AU7", 0.3)),
    control("eyesWide", "AU5", "both upper lids raised", "eye", **_both("AU5")),
    control("blink", "AU43", "both eyes closed", "eye", **_both("AU43")),
    control("squint", "AU6+AU7", "cheeks up, lids narrowed", "eye", **_both("AU6", 0.5), **_both("AU7", 1.0)),
    control("sneer_L", "AU9+AU10", "nose wrinkled, upper lip raised, left", "nose", AU9_L=1.0, AU10_L=0.7),
    control("sneer_R", "AU9+AU10", "nose wrinkled, upper lip raised, right", "nose", AU9_R=1.0, AU10_R=0.7),
    control("smile_L", "AU12+AU6", "lip corner and cheek up, left", "mouth", AU12_L=1.0, AU6_L=0.5),
    control("smile_R", "AU12+AU6", "lip corner and cheek up, right", "mouth", AU12_R=1.0, AU6_R=0.5),
    control("frown", "AU15+AU17", "corners down, chin up", "mouth", **_both("AU15"), AU17=0.4),
    control("mouthWide", "AU20", "lips stretched sideways", "mouth", **_both("AU20")),
    control("pout", "AU18+AU17", "lips pushed forward", "mouth", AU18=1.0, AU17=0.3),
    control("lipsThin", "AU24+AU20", "lips pressed thin", "mouth", AU24=1.0, **_both("AU20", 0.15)),
    control("lowerLipDown", "AU16+AU15", "lower lip pulled down", "mouth", AU16=1.0, **_both("AU15", 0.2)),
    control("jawDrop", "AU26+AU16", "jaw open", "jaw", AU26=1.0, AU16=0.25),
)


def _bruno_accessories(shape: HeadShape) -> Accessories:
    return Accessories(
        static=[hair(shape, "#2a1c13", hairline=0.78, bottom_front=0.05, bottom_back=-0.3, thickness=0.06)]
        + ears(shape, "#c68a60")
        + bust("#c68a60", "#7a4a3a", neck_radius=0.44),
    )


BRUNO = CharacterSpec(
    name="bruno",
    title="Bruno",
    role="secondary",
    description="Stylized man with a broad jaw and small eyes; a coarser rig of combined controls.",
    face=FaceSpec(
        palette=Palette(skin="#c98d63", lip="#a55f54", iris="#6b4528", brow="#24170f", lash="#24170f"),
        head_radii=(1.06, 1.1, 1.0),
        squareness=2.4,
        jaw_narrowing=0.08,
        bumps=(
            Bump(0.0, -0.12, 0.12, 0.1, 0.13),  # nose
            Bump(0.0, 0.03, 0.06, 0.16, 0.045),  # bridge
            Bump(0.09, -0.16, 0.06, 0.05, 0.035, mirrored=True),  # nostrils
            Bump(0.34, 0.34, 0.22, 0.07, 0.035, mirrored=True),  # heavy brow ridge
            Bump(0.0, -0.85, 0.22, 0.12, 0.04),  # chin
        ),
        mouth_pitch=-0.48,
        mouth_half_angle=0.3,
        lip_bulge=0.035,
        lip_height=0.085,
        eye_radius=0.17,
        eye_yaw=0.33,
        eye_pitch=0.13,
        eye_protrusion=0.4,
        iris_angle=0.55,
        pupil_angle=0.25,
        lid_open_deg=18.0,
        brow_inner=(0.1, 0.36),
        brow_outer=(0.6, 0.34),
        brow_arch=0.025,
        brow_thickness=0.08,
    ),
    look=Look(roughness=0.68, metalness=0.0),
    controls=BRUNO_CONTROLS,
    accessories=_bruno_accessories,
)


# --- Finn: a fish ----------------------------------------------------------------------------------------
FINN_CONTROLS = (
    control("ridgesUp", "AU1+AU2", "brow ridges raised", "brow", **_both("AU1", 0.8), **_both("AU2", 1.0)),
    control("ridgesAngry", "AU4", "brow ridges down and in", "brow", **_both("AU4")),
    control("ridgesSad", "AU1+AU4", "inner ridges up, drawn together", "brow", **_both("AU1"), **_both("AU4", 0.4)),
    control("eyesBulge", "AU5", "eyes wide open", "eye", **_both("AU5")),
    control("eyesShut", "AU43", "eyes shut", "eye", **_both("AU43")),
    control("eyesSquint", "AU6+AU7", "eyes narrowed from below", "eye", **_both("AU7", 0.8), **_both("AU6", 0.6)),
    control("grin", "AU12+AU6", "mouth corners up", "mouth", **_both("AU12"), **_both("AU6", 0.3)),
    control("sulk", "AU15+AU17", "mouth corners down", "mouth", **_both("AU15"), AU17=0.5),
    control("pout", "AU18+AU24", "lips pushed out", "mouth", AU18=1.0, AU24=0.3),
    control("gape", "AU26+AU20", "mouth wide open", "mouth", AU26=1.0, **_both("AU20", 0.25)),
    control("lipCurl", "AU10", "upper lip curled up on both sides", "mouth", **_both("AU10")),
    control("grimace", "AU20+AU16", "lips stretched, teeth bared", "mouth", **_both("AU20"), AU16=0.3),
    control("finsFlare", "-", "dorsal fin up, pectoral fins spread", "fins", finsFlare=1.0),
    control("finsDroop", "-", "fins folded down", "fins", finsDroop=1.0),
)


def _finn_accessories(shape: HeadShape) -> Accessories:
    fins = Fins(shape, "#f2a93b")
    return Accessories(
        static=[fins.tail()],
        moving=[fins.dorsal(), fins.pectoral(1), fins.pectoral(-1)],
        actions={"finsFlare": Fins.action(flare=True), "finsDroop": Fins.action(flare=False)},
    )


# Fins and antennas carry one more cue: up for the aroused classes, down for the low ones (per variant).
_APPENDAGE_CUES = {
    "anger": ("up", (0.2, 0.4, 0.6)),
    "disgust": ("down", (0.15, 0.25, 0.35)),
    "fear": ("up", (0.3, 0.6, 0.9)),
    "joy": ("up", (0.15, 0.3, 0.45)),
    "sadness": ("down", (0.35, 0.65, 0.95)),
    "surprise": ("up", (0.3, 0.55, 0.85)),
}


def _appendage_extras(up: str, down: str) -> dict[str, list[dict[str, float]]]:
    return {
        expression: [{up if way == "up" else down: value} for value in values]
        for expression, (way, values) in _APPENDAGE_CUES.items()
    }


FINN = CharacterSpec(
    name="finn",
    title="Finn",
    role="secondary",
    description="A cartoon fish with fins that flare and droop; a non-human rig of its own.",
    face=FaceSpec(
        palette=Palette(skin="#3a8cc8", lip="#f08a3c", belly="#dfeef6", brow="#1c4a75", lash="#163a5c",
                        iris="#1e2a36", pupil="#050608", cavity="#4a1620"),
        head_radii=(1.0, 0.92, 1.45),
        jaw_narrowing=0.0,
        bumps=(Bump(0.0, 0.55, 0.35, 0.3, 0.05),),
        mouth_pitch=-0.14,
        mouth_half_angle=0.4,
        lip_height=0.14,
        lip_bulge=0.11,
        has_teeth=False,
        eye_yaw=0.42,
        eye_pitch=0.32,
        eye_radius=0.28,
        eye_protrusion=0.6,
        iris_angle=0.62,
        pupil_angle=0.34,
        brow_inner=(0.16, 0.62),
        brow_outer=(0.62, 0.6),
        brow_arch=0.04,
        brow_thickness=0.07,
        view_target=(0.0, 0.05, 0.0),
        view_distance=6.2,
    ),
    look=Look(roughness=0.45, metalness=0.0),
    controls=FINN_CONTROLS,
    accessories=_finn_accessories,
    pose_extras=_appendage_extras("finsFlare", "finsDroop"),
)


# --- Bolt: a robot ---------------------------------------------------------------------------------------
BOLT_CONTROLS = (
    control("browBarsUp", "AU1+AU2", "brow bars raised", "brow", **_both("AU1", 0.7), **_both("AU2", 1.0)),
    control("browBarsDown", "AU4", "brow bars lowered and angled in", "brow", **_both("AU4")),
    control("browBarsWorry", "AU1+AU4", "brow bars tilted up in the middle", "brow", **_both("AU1"), **_both("AU4", 0.5)),
    control("shuttersOpen", "AU5", "eye shutters retracted", "eye", **_both("AU5")),
    control("shuttersClose", "AU43", "eye shutters closed", "eye", **_both("AU43")),
    control("shuttersNarrow", "AU7+AU6", "eye shutters narrowed", "eye", **_both("AU7"), **_both("AU6", 0.4)),
    control("grilleSmile", "AU12+AU6", "grille corners up", "mouth", **_both("AU12"), **_both("AU6", 0.2)),
    control("grilleFrown", "AU15", "grille corners down", "mouth", **_both("AU15")),
    control("grilleOpen", "AU26+AU20", "grille open and a little wider", "mouth", AU26=1.0, **_both("AU20", 0.15)),
    control("grilleStretch", "AU20", "grille stretched wide", "mouth", **_both("AU20")),
    control("grilleSneer_L", "AU10+AU12", "grille lifted on the left", "mouth", AU10_L=1.0, AU12_L=0.2),
    control("grilleSneer_R", "AU10+AU12", "grille lifted on the right", "mouth", AU10_R=1.0, AU12_R=0.2),
    control("grilleTight", "AU24+AU18", "grille pressed shut", "mouth", AU24=1.0, AU18=0.3),
    control("antennaPerk", "-", "antennas upright", "antenna", antennaPerk=1.0),
    control("antennaDroop", "-", "antennas drooping", "antenna", antennaDroop=1.0),
)


def _bolt_accessories(shape: HeadShape) -> Accessories:
    antennas = Antennas(shape, "#59636e", "#ff5a4f")
    neck = bust("#59636e", "#3c4550", neck_radius=0.3, top=-0.7)
    return Accessories(
        static=ears(shape, "#59636e", pitch=0.05) + neck,
        moving=antennas.build(1) + antennas.build(-1),
        actions={"antennaPerk": antennas.action(perk=True), "antennaDroop": antennas.action(perk=False)},
    )


BOLT = CharacterSpec(
    name="bolt",
    title="Bolt",
    role="secondary",
    description="A boxy robot with shutter lids, brow bars, a grille mouth and antennas.",
    face=FaceSpec(
        palette=Palette(skin="#a8b4bf", lip="#46505b", cavity="#10151b", teeth="#dfe7ee", brow="#2d343c",
                        lash="#2d343c", sclera="#1d2731", iris="#39d3ff", pupil="#0a1822"),
        head_radii=(1.0, 0.95, 0.9),
        squareness=4.0,
        jaw_narrowing=0.0,
        mouth_pitch=-0.45,
        mouth_half_angle=0.4,
        lip_height=0.06,
        lip_bulge=0.025,
        has_tongue=False,
        eye_yaw=0.38,
        eye_pitch=0.14,
        eye_radius=0.25,
        eye_protrusion=0.5,
        iris_angle=0.6,
        pupil_angle=0.25,
        brow_inner=(0.14, 0.44),
        brow_outer=(0.62, 0.42),
        brow_arch=0.0,
        brow_thickness=0.06,
        brow_square=True,
        brow_travel=1.1,
        view_target=(0.0, 0.25, 0.0),
        view_distance=6.8,
    ),
    look=Look(roughness=0.38, metalness=0.35, eye_roughness=0.08),
    controls=BOLT_CONTROLS,
    accessories=_bolt_accessories,
    pose_extras=_appendage_extras("antennaPerk", "antennaDroop"),
)

CHARACTERS: tuple[CharacterSpec, ...] = (MIRA, BRUNO, FINN, BOLT)


def character(name: str) -> CharacterSpec:
    for spec in CHARACTERS:
        if spec.name == name:
            return spec
    raise KeyError(f"unknown character {name!r}; known: {', '.join(s.name for s in CHARACTERS)}")

