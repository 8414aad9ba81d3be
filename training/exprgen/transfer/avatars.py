"""`exprgen evaluate avatars`: do users' avatars, driven from the primary's rig as the page drives them, read
as the face's expression? (issue 28)

On the test faces of `exprgen evaluate transfer` (TEST_SETS), the primary's rig from the transfer network
drives each sample avatar of models/avatars through the page's drivers' twins (exprgen.transfer.avatar_rigs);
each render is read by the SCNN on its unseen-character path, against the same avatar's rest render. An
avatar file has no keypoints in the manifest, so its crop comes from the face pipeline the page uses on its
rest render: the face mesh's eye corners, nose tip and mouth, the landmarks a manifest character's keypoints
are made of (CharacterGeometry.keypoints, exprgen.geometry.features.alignment_keypoints), one matrix for
every render of it, since the character never moves. (BlazeFace's own keypoints, tried first, sit 0.3 to
0.36 of the eye distance higher on the primary's large upper lids, and read her through them 81.7% as the
HCNN against 93.5% through her manifest keypoints.) The
primary itself is read the same way (and through its manifest keypoints and shipped rest crop, as `evaluate
transfer` reads it), so the avatars are compared with it on equal terms. Blind sheets of each, shuffled and
numbered with the key apart (exprgen.transfer.readability's), let a person say whether they agree.
"""

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from exprgen.data.characters import character_crop, crop_renders
from exprgen.geometry.character import CharacterGeometry
from exprgen.data.expressions import IMAGE_SIZE
from exprgen.face.align import crop_matrix
from exprgen.geometry.features import alignment_keypoints, geometric_features, human_points
from exprgen.geometry.human import crop_points
from exprgen.transfer.avatar_rigs import ArkitRig, VrmRig
from exprgen.transfer.evaluate import RENDER_SIZE, TEST_SETS, agreement, class_mean, sample_test_faces
from exprgen.transfer.readability import (SHEET_SIZE, add_naming, face_scores_table, namings_of, write_blind_sheet,
                                          write_key)
from exprgen.transfer.runtime import TransferNetworks
from exprgen_core.errors import UserError
from exprgen_core.paths import AVATARS_DIR

SHEET_FACES = 28
"""Renders per blind sheet: as many as readability's face sheets (four a class)."""
KEYPOINT_RENDER_SIZE = 2 * RENDER_SIZE
"""The side of the rest render the face mesh finds an avatar's keypoints on, then scaled to RENDER_SIZE: at
128 px it found no face on Finn and put Mira's eyes 0.16 of the eye distance from her own keypoints, at 256 px
0.14 (and her mouth 0.06 against 0.02); the SCNN then read the evaluation's renders as the HCNN's class a point
or two more often (reports/avatars). web/src/viewer/PerceptionReader.js, the page's twin, does the same."""
KEYPOINT_NAMES = ("right eye", "left eye", "nose tip", "mouth", "right ear", "left ear")


@dataclass(frozen=True)
class Avatar:
    key: str
    title: str
    file: str | None
    """Under models/avatars; None for the primary, rendered from the manifest."""
    driver: str
    """"arkit", "vrm", or "primary" (its own rig)."""


AVATARS = (
    Avatar("mira", "Mira, the primary (reference)", None, "primary"),
    Avatar("arkit-head", "ARKit head (arkit-head.glb, 52 shapes)", "arkit-head.glb", "arkit"),
    Avatar("vrm", "VRM 1.0 avatar (mira.vrm)", "mira.vrm", "vrm"),
)


class Stage:
    """One avatar on the renderer, its driver, and its crop from the keypoints found on its rest render."""

    def __init__(self, avatar: Avatar, renderer, pipeline, primary: dict, avatars_dir: Path) -> None:
        self.avatar, self.renderer = avatar, renderer
        self.path = None if avatar.file is None else avatars_dir / avatar.file
        if self.path is None:
            self.driver = None
        else:
            parameters = renderer.load_file(self.path, RENDER_SIZE)
            self.driver = (ArkitRig.bind(parameters) if avatar.driver == "arkit"
                           else VrmRig.bind(parameters, primary))
        self.primary = primary["name"]
        rest = self.frames([{}], RENDER_SIZE)[0]
        self.keypoints = rest_keypoints(pipeline, self.frames([{}], KEYPOINT_RENDER_SIZE)[0], avatar.title)
        self.matrix = crop_matrix(self.keypoints, IMAGE_SIZE)
        self.rest_crop = crop_renders(rest[None], self.matrix)[0]

    def rigs(self, primary_rigs: list[dict[str, float]]) -> list[dict[str, float]]:
        """The avatar's rigs for rigs of the primary, as the page's driver gives them."""
        return primary_rigs if self.driver is None else [self.driver.rig_from_primary(rig) for rig in primary_rigs]

    def frames(self, rigs: list[dict[str, float]], size: int) -> np.ndarray:
        if self.path is None:
            return self.renderer.render_frames(self.primary, rigs, size)
        return self.renderer.render_file_frames(self.path, rigs, size)


def rest_keypoints(pipeline, rest: np.ndarray, title: str, size: int = RENDER_SIZE) -> np.ndarray:
    """(6, 2) alignment keypoints of a rest render (KEYPOINT_RENDER_SIZE square), from the face mesh's
    landmarks (a FacePipeline with `landmarks`), in pixels of a `size` render of it: the points a manifest
    character's keypoints are made of; UserError when no face is found."""
    face = pipeline.detect(rest)
    if face is None:
        raise UserError(f"avatars: the face pipeline finds no face in {title}'s rest render; the crop needs its "
                        "eyes and mouth")
    return alignment_keypoints(human_points(face.landmarks)) * (size / rest.shape[1])


def keypoint_check(keypoints: np.ndarray, entry: dict, size: int = RENDER_SIZE) -> dict:
    """(6, 2) keypoints found on a manifest character's rest render (rest_keypoints) beside its own
    (CharacterGeometry.keypoints, the manifest's restKeypoints), each distance in pixels and in interocular
    distances."""
    own = CharacterGeometry.load(entry).keypoints(size)
    interocular = float(np.linalg.norm(own[1] - own[0]))
    distances = np.linalg.norm(keypoints - own, axis=1)
    return {"size": size, "interocular_px": interocular, "found": keypoints.round(2).tolist(),
            "manifest": own.round(2).tolist(), "distance_px": distances.round(2).tolist(),
            "distance_interocular": (distances / interocular).round(3).tolist()}


def sheet_faces(hcnn: np.ndarray, classes: int, count: int, rng: np.random.Generator) -> np.ndarray:
    """`count` face indices, as even over the HCNN's classes as the faces allow (each class's share rounds
    down; the rest drawn from all), sorted."""
    chosen = []
    for c in range(classes):
        members = np.flatnonzero(hcnn == c)
        chosen += list(rng.choice(members, min(len(members), count // classes), replace=False))
    rest = np.setdiff1d(np.arange(len(hcnn)), chosen)
    if len(chosen) + len(rest) < count:
        raise UserError(f"avatars: {len(hcnn)} test faces are fewer than the {count} a sheet shows; raise --per-set")
    chosen += list(rng.choice(rest, count - len(chosen), replace=False))
    return np.sort(np.array(chosen))


def evaluate_avatars(out_dir: Path, models_dir: Path, per_set: int, sheet_faces_count: int = SHEET_FACES,
                     seed: int = 0, avatars_dir: Path = AVATARS_DIR) -> list[Path]:
    """Drive, render and read every AVATARS entry on `per_set` faces of every test set; write results.json,
    README.md, a blind sheet per avatar and their key (out_dir/key/); returns the paths written."""
    from exprgen.face.pipeline import FacePipeline, FacePipelineOptions
    from exprgen.render.renderer import CharacterRenderer

    networks = TransferNetworks.load(models_dir)
    entries = {entry["name"]: entry for entry in networks.manifest["characters"]}
    primary = entries[networks.primary]
    parts = [sample_test_faces(test_set, per_set, seed) for test_set in TEST_SETS]
    images, labels = np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
    sets = np.concatenate([[t.key] * len(p[1]) for t, p in zip(TEST_SETS, parts)])
    transferred = networks.transfer(images, geometric_features(crop_points(images, models_dir)))
    hcnn = transferred.expression.argmax(1)
    primary_rigs = [dict(zip(networks.parameters[networks.primary], map(float, rig)))
                    for rig in transferred.rigs[networks.primary]]
    classes = len(networks.classes)
    rng = np.random.default_rng(seed)
    on_sheet = sheet_faces(hcnn, classes, sheet_faces_count, rng)
    results = {"faces": len(hcnn), "per_set": per_set, "sets": [t.key for t in TEST_SETS],
               "classes": list(networks.classes),
               "hcnn_classes": np.bincount(hcnn, minlength=classes).tolist(), "avatars": {}}
    out_dir.mkdir(parents=True, exist_ok=True)
    written, key = [], {}
    with CharacterRenderer(models_dir=models_dir) as renderer, \
            FacePipeline(FacePipelineOptions(tiles=False, landmarks=True, models_dir=models_dir)) as pipeline:
        for avatar in tqdm(AVATARS, desc="avatars", leave=False):
            stage = Stage(avatar, renderer, pipeline, primary, avatars_dir)
            rigs = stage.rigs(primary_rigs)
            frames = stage.frames(rigs, RENDER_SIZE)
            readings = {"rest render": networks.perceive(crop_renders(frames, stage.matrix), stage.rest_crop)}
            if avatar.file is None:
                results["keypoints"] = keypoint_check(stage.keypoints, primary)
                readings["manifest"] = networks.perceive(crop_renders(frames, character_crop(primary, RENDER_SIZE)),
                                                         networks.primary)
            results["avatars"][avatar.key] = {"title": avatar.title, "keypoints": stage.keypoints.round(2).tolist(),
                                              "readings": {}}
            for path, probabilities in readings.items():
                overall, per_class, confusion = agreement(hcnn, probabilities, classes)
                per_set_agreement = {t.key: float(np.mean(probabilities[sets == t.key].argmax(1)
                                                          == hcnn[sets == t.key])) for t in TEST_SETS}
                results["avatars"][avatar.key]["readings"][path] = {
                    "agreement": overall, "per_class": per_class, "class_mean": class_mean(per_class),
                    "per_set": per_set_agreement, "confusion": confusion.tolist()}
            items = [({"face": f"{sets[i]}:{i}", "true": networks.classes[labels[i]],
                       "hcnn": networks.classes[hcnn[i]]}, rigs[i]) for i in on_sheet]
            paths, key[f"faces-{avatar.key}"] = write_blind_sheet(
                out_dir, f"faces-{avatar.key}", items, lambda batch: stage.frames(batch, SHEET_SIZE),
                networks.classes, rng)
            written += paths
    written.append(write_key(out_dir, key))
    return written + write_results(out_dir, results)


def write_results(out_dir: Path, results: dict | None = None, scores: dict | None = None,
                  named_by: str | None = None) -> list[Path]:
    """results.json (`results` in place of the evaluation there; `scores`, score_sheets' of what `named_by`
    wrote, beside it with the other namers') and README.md from it."""
    path = out_dir / "results.json"
    saved = json.loads(path.read_text()) if path.is_file() else {}
    if results is not None:
        saved = {**results, **({"scores": saved["scores"]} if "scores" in saved else {})}
    if scores is not None:
        saved["scores"] = add_naming(saved.get("scores"), named_by, scores)
    if "avatars" not in saved:
        raise UserError(f"{path} holds no evaluation: run `exprgen evaluate avatars` before --score")
    path.write_text(json.dumps(saved, indent=2) + "\n")
    readme = out_dir / "README.md"
    readme.write_text(markdown(saved))
    return [path, readme]


def _percent(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f}%"


def markdown(results: dict) -> str:
    classes = results["classes"]
    counts = ", ".join(f"{c} {n}" for c, n in zip(classes, results["hcnn_classes"]))
    lines = ["# Users' avatars: do they read as the face's expression?", "",
             "Written by `exprgen evaluate avatars` (and `--score`, a person's names of the blind sheets); every "
             "number is also in `results.json`. Issue 28 asks for at least 85% agreement with the HCNN's class "
             "for the ARKit head and the VRM avatar.", "",
             f"Faces: {results['faces']}, {results['per_set']} drawn at random from each test set of `exprgen "
             f"evaluate transfer` ({', '.join(results['sets'])}). The HCNN's classes among them: {counts}. The "
             "transfer network's rig of the primary drives each avatar through the page's drivers "
             "(`exprgen.transfer.avatar_rigs`, the twins of `web/src/rigs/ArkitRig.js` and `VrmRig.js`); each is "
             f"rendered at {RENDER_SIZE} px in the model's own view and read by the SCNN against its own rest "
             "render, cropped at the face mesh's eyes, nose and mouth found on a "
             f"{KEYPOINT_RENDER_SIZE} px render of that rest (the landmarks a manifest character's keypoints are "
             "made of; one crop for every render).", ""]
    header = "| avatar | crop | agreement | class mean | " + " | ".join(classes) + " |"
    lines += ["## Agreement with the HCNN's class", "", header, "|---|---|---:|---:|" + "---:|" * len(classes)]
    for avatar in results["avatars"].values():
        for path, reading in avatar["readings"].items():
            crop = ("face mesh on the rest render" if path == "rest render"
                    else "manifest keypoints, shipped rest crop")
            lines.append(f"| {avatar['title']} | {crop} | {_percent(reading['agreement'])} | "
                         f"{_percent(reading['class_mean'])} | "
                         + " | ".join(_percent(v) for v in reading["per_class"]) + " |")
    lines += ["", "Per test set (crops from the rest render):", "", "| avatar | " + " | ".join(results["sets"]) + " |",
              "|---|" + "---:|" * len(results["sets"])]
    for avatar in results["avatars"].values():
        per_set = avatar["readings"]["rest render"]["per_set"]
        lines.append(f"| {avatar['title']} | " + " | ".join(_percent(per_set[s]) for s in results["sets"]) + " |")
    check = results["keypoints"]
    lines += ["", "## The keypoints found on the primary", "",
              f"The face mesh on Mira's rest render ({KEYPOINT_RENDER_SIZE} px, in pixels of {check['size']}) "
              "beside her manifest keypoints "
              "(`restKeypoints`, made of the same landmarks of her own mesh: eye corners, nose tip, mouth; the "
              f"'ears' are the outer eye corners); her interocular distance is {check['interocular_px']:.1f} px. "
              "Only the eyes and the mouth place the crop.", "",
              "| keypoint | found (px) | manifest (px) | distance (px) | / interocular |", "|---|---|---|---:|---:|"]
    for name, found, own, px, share in zip(KEYPOINT_NAMES, check["found"], check["manifest"],
                                           check["distance_px"], check["distance_interocular"]):
        lines.append(f"| {name} | {found[0]:.1f}, {found[1]:.1f} | {own[0]:.1f}, {own[1]:.1f} | {px:.1f} | "
                     f"{share:.2f} |")
    lines += ["", "## Blind sheets", "",
              f"`faces-<avatar>.png`: {SHEET_FACES} faces, as even over the HCNN's classes as the faces allow, each "
              "avatar at the face's rig, shuffled and numbered; the key is in `key/` (read it after naming). Write "
              "one `NUMBER CLASS` a line in `names-faces-<avatar>.txt`, then run `exprgen evaluate avatars --score "
              "--named-by WHO`. Several people may name the same sheets, one after the other: each naming is kept "
              "beside the others, its names too (in `results.json`).", ""]
    namings = namings_of(results.get("scores"))
    for naming in namings:
        lines += [*face_scores_table(naming), ""]
    if not namings:
        lines.append("Not named yet.")
    return "\n".join(lines) + "\n"
