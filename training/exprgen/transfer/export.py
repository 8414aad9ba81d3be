"""ONNX for the browser and the command line: the transfer graph and the SCNN, with their manifest entries.

transfer.onnx takes an aligned face crop and the face's geometry and gives everything at once, in one
onnxruntime call:

    input       (N, 1, 48, 48)  the HCNN's preprocessing
    geometry    (N, F)          the face's geometric features (exprgen.geometry.features, FEATURES order)
                                from its face-mesh landmarks
    expressiveness (N, 1)       how far past the recipe's own strength the characters go: the primary's rig
                                is multiplied by it (clipped to [0, 1]) before the C-MLPs read it; 1 is
                                the recipe (exprgen.networks.expressive's gain), 0 rest
    expression  (N, 7)          probabilities in `classes` order (the HCNN, mirror-averaged)
    rig_<name>  (N, P)          each character's rig in its parameter order: the primary's from the 3D-CNN's
                                class experts (mirror-averaged, left and right swapped for the mirror),
                                blended by the HCNN's tempered logits, moved to follow the face's geometry and
                                made as strong as the expression (exprgen.networks.expressive); each
                                secondary's from its C-MLP on the primary's, made as strong against its own
                                key poses

The 3D-CNN's convolutions are the HCNN's (frozen in its training), so the graph runs them once per view.

scnn.onnx takes an aligned 48x48 crop of a character render stacked with the same character's rest-pose
crop, (N, 2, 48, 48), and gives expression logits (mirror-averaged; exprgen.networks.scnn.RestRelative). Its
manifest entry carries every shipped character's rest crop (`restCrops`). judge.onnx is the evaluation's
independent reader of the crops alone (exprgen.stages.scnn).
"""

import base64
import hashlib
from pathlib import Path

import numpy as np
import torch
from torch import nn

from exprgen.characters.landmarks import LANDMARKS
from exprgen_core.manifest import expression_classes
from exprgen.geometry.character import CharacterGeometry
from exprgen.geometry.features import FEATURES, HUMAN_LANDMARKS
from exprgen_core.manifest import read_manifest, update_manifest
from exprgen.render.rigs import character_entry
from exprgen.networks.cmlp import Cmlp
from exprgen.networks.export import HCNN_VIEW_MIRROR, HCNN_VIEW_ZOOMS, INPUT_NAME, OUTPUT_NAME, export_checked
from exprgen.networks.expressive import ExpressiveRig, Intensity, middle_strengths
from exprgen.networks.hcnn import Hcnn
from exprgen.networks.preprocess import PREPROCESSING
from exprgen.networks.rigcnn import RigCnn, mirror_permutation
from exprgen.networks.views import ViewAveraged
from exprgen.stages.pipeline import TrainedPipeline

TRANSFER_FILE = "transfer.onnx"
SCNN_FILE = "scnn.onnx"
JUDGE_FILE = "judge.onnx"
EXPRESSION_OUTPUT = "expression"
GEOMETRY_INPUT = "geometry"
EXPRESSIVENESS_INPUT = "expressiveness"
MAX_EXPRESSIVENESS = 2.0
"""The most a user may ask for: past twice the recipe's strength every rig is at its range's end."""


def rig_output(character: str) -> str:
    return f"rig_{character}"


class FacePass(nn.Module):
    """The HCNN's convolutions once, then both heads on their features: (N, 1, 48, 48) images ->
    (N, classes + classes * parameters), the HCNN's logits then every class's 3D-CNN expert rig, flattened
    (one tensor, so ViewAveraged can average it over each face's views and their mirror images)."""

    def __init__(self, hcnn: Hcnn, rigcnn: RigCnn) -> None:
        super().__init__()
        frozen = rigcnn.trunk.stages.state_dict()
        if any(not torch.equal(value, frozen[name]) for name, value in hcnn.stages.state_dict().items()):
            raise ValueError("FacePass: the 3D-CNN's convolutions are not this HCNN's; train it from this HCNN "
                             "(`exprgen train all` does)")
        self.hcnn = hcnn
        self.rigcnn = rigcnn

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        features = self.hcnn.forward_features(images)  # (N, D)
        experts = self.rigcnn.forward_head(features)  # (N, classes, parameters)
        return torch.cat([self.hcnn.forward_head(features), experts.flatten(1)], dim=1)

    def mirror_permutation(self) -> list[int]:
        """The mirror's output order: logits stay, each expert's left and right controls swap."""
        classes, parameters = self.rigcnn.config.classes, len(self.rigcnn.config.parameters)
        rig = mirror_permutation(self.rigcnn.config.parameters)
        return list(range(classes)) + [classes + c * parameters + j for c in range(classes) for j in rig]


class TransferGraph(nn.Module):
    def __init__(self, hcnn: Hcnn, rigcnn: RigCnn, primary_rig: ExpressiveRig, cmlps: dict[str, Cmlp],
                 intensities: dict[str, Intensity]) -> None:
        """`intensities`: each secondary's Intensity (its key poses'), in the order of `cmlps`."""
        super().__init__()
        face_pass = FacePass(hcnn, rigcnn)
        self.faces = ViewAveraged(face_pass, HCNN_VIEW_ZOOMS, face_pass.mirror_permutation(), hcnn.config.image_size,
                                  HCNN_VIEW_MIRROR)
        self.classes = rigcnn.config.classes
        self.parameters = len(rigcnn.config.parameters)
        self.primary_rig = primary_rig
        self.secondaries = list(cmlps)
        self.cmlps = nn.ModuleList(cmlps.values())
        if list(intensities) != self.secondaries:
            raise ValueError("TransferGraph: give each secondary's Intensity, in the C-MLPs' order")
        self.intensities = nn.ModuleList(intensities.values())

    def forward(self, images: torch.Tensor, geometry: torch.Tensor,
                expressiveness: torch.Tensor) -> tuple[torch.Tensor, ...]:
        both = self.faces(images)  # (N, classes + classes * parameters), averaged over the views
        logits = both[:, :self.classes]
        experts = both[:, self.classes:].reshape(-1, self.classes, self.parameters)  # (N, classes, parameters)
        primary = (self.primary_rig(experts, logits, geometry) * expressiveness).clamp(0.0, 1.0)  # (N, parameters)
        weights = self.primary_rig.weights(logits)
        # Each secondary's C-MLP reads the primary's rig; its rig is then intensified against its own key
        # poses, towards the target the expressiveness scales, as the primary's was.
        secondaries = [intensity(cmlp(primary), weights, expressiveness[:, 0])
                       for cmlp, intensity in zip(self.cmlps, self.intensities)]
        return (torch.softmax(logits, dim=1), primary, *secondaries)


def publish(trained: TrainedPipeline, models_dir: Path, command: str) -> list[dict]:
    """Write transfer.onnx, scnn.onnx and judge.onnx (each checked against torch) and their manifest entries;
    also the geometric baseline's calibration. Returns the entries."""
    manifest = read_manifest(models_dir / "manifest.json")
    classes = list(expression_classes())
    neutral = classes.index("neutral")
    intensities = {name: Intensity(trained.primary_rig.config,
                                   middle_strengths(character_entry(manifest, name)["keyPoses"],
                                                    list(cmlp.config.outputs), tuple(classes)), neutral)
                   for name, cmlp in trained.cmlps.items()}
    graph = TransferGraph(trained.hcnn, trained.rigcnn, trained.primary_rig, trained.cmlps, intensities)
    primary = trained.rigcnn.config.character
    characters = [primary, *graph.secondaries]
    outputs = [EXPRESSION_OUTPUT, *(rig_output(name) for name in characters)]
    c = trained.hcnn.config
    shape = (c.in_channels, c.image_size, c.image_size)
    space = trained.human_space

    def plausible_geometry(size: int, generator: torch.Generator) -> torch.Tensor:
        spread = torch.randn(size, len(FEATURES), generator=generator)
        return torch.from_numpy(space.neutral).float() + spread * torch.from_numpy(space.scale).float()

    def plausible_expressiveness(size: int, generator: torch.Generator) -> torch.Tensor:
        return torch.rand(size, 1, generator=generator) * 2

    transfer_bytes = export_checked(graph, models_dir / TRANSFER_FILE, shape, outputs,
                                    extra_inputs={GEOMETRY_INPUT: plausible_geometry,
                                                  EXPRESSIVENESS_INPUT: plausible_expressiveness})
    pair_shape = (2, c.image_size, c.image_size)
    scnn_bytes = export_checked(ViewAveraged(trained.scnn), models_dir / SCNN_FILE, pair_shape, [OUTPUT_NAME])
    judge_bytes = export_checked(ViewAveraged(trained.judge), models_dir / JUDGE_FILE, shape, [OUTPUT_NAME])
    parameters = {primary: list(trained.rigcnn.config.parameters),
                  **{name: list(cmlp.config.outputs) for name, cmlp in trained.cmlps.items()}}
    image_input = [{"name": INPUT_NAME, "shape": ["batch", *shape], "dtype": "float32"}]
    transfer = {
        "name": "transfer",
        "file": TRANSFER_FILE,
        **_digest(transfer_bytes),
        "inputs": [*image_input, {
            "name": GEOMETRY_INPUT, "shape": ["batch", len(FEATURES)], "dtype": "float32",
            "features": list(FEATURES),
            "landmarks": {name: HUMAN_LANDMARKS[name] for name in LANDMARKS},
            "meaning": "the face's geometric features (exprgen.geometry.features), in `features` order, from "
                       "the face-mesh landmarks that `landmarks` names (their indices among the mesh's 468), in "
                       "any one pixel frame: the features are measured in the face's own frame",
        }, {
            "name": EXPRESSIVENESS_INPUT, "shape": ["batch", 1], "dtype": "float32", "default": 1.0,
            "range": [0.0, MAX_EXPRESSIVENESS],
            "meaning": "multiplies the primary's rig (clipped to [0, 1]) before the secondaries' C-MLPs read it: "
                       "1 is the recipe's own exaggeration, below it subtler characters, above it bolder ones",
        }],
        "outputs": [{"name": EXPRESSION_OUTPUT, "shape": ["batch", len(classes)], "dtype": "float32",
                     "meaning": "expression probabilities in `classes` order"}]
        + [{"name": rig_output(name), "shape": ["batch", len(parameters[name])], "dtype": "float32",
            "character": name, "parameters": parameters[name]} for name in characters],
        "preprocessing": {**PREPROCESSING, "output": "expression: probabilities (softmax inside the graph); "
                          "rig_<character>: values in [0, 1] in that character's parameter order"},
        "classes": classes,
        "primary": primary,
        "training": {"command": command, "stages": {name: _summary(h) for name, h in trained.history.items()}},
    }
    def reader(name: str, file: str, data: bytes, trained_on: list[str], note: str, inputs: list[dict]) -> dict:
        return {
            "name": name,
            "file": file,
            **_digest(data),
            "inputs": inputs,
            "outputs": [{"name": OUTPUT_NAME, "shape": ["batch", len(classes)], "dtype": "float32"}],
            "preprocessing": {**PREPROCESSING, "crop": "the character render's fixed aligned crop "
                              "(exprgen.data.characters.character_crop: its rest-pose eyes and mouth, seen "
                              "through its view, to FER2013's positions)"},
            "classes": classes,
            "trainedOn": trained_on,
            "note": note,
        }

    pair_input = [{"name": INPUT_NAME, "shape": ["batch", *pair_shape], "dtype": "float32",
                   "channels": ["crop", "rest"],
                   "meaning": "channel 0: the character image's crop; channel 1: the same character's crop at "
                              "rest (every parameter 0, `restCrops` for the shipped ones); both preprocessed"}]
    scnn = reader("scnn", SCNN_FILE, scnn_bytes, trained.scnn_characters,
                  f"the SCNN, from the HCNN's weights, reading each crop against its character's rest pose; "
                  f"{trained.held_out} held out of its training, {len(trained.scnn_variants)} training "
                  "variants in it (exprgen.characters.variants)", pair_input)
    scnn["restCrops"] = {name: base64.b64encode(np.ascontiguousarray(rest, dtype=np.uint8).tobytes()).decode()
                         for name, rest in trained.rest_crops.items()}
    scnn["restCropFormat"] = (f"base64 of {c.image_size}x{c.image_size} uint8 gray pixels, row by row, not "
                              "equalized: each character's rest pose rendered and cropped as its database is")
    # What a client needs to crop a render as the SCNN's images were, without the character's mesh: the
    # alignment keypoints scale with the render's side.
    scnn["restKeypoints"] = {
        name: CharacterGeometry.load(character_entry(manifest, name), models_dir).keypoints(1).tolist()
        for name in trained.rest_crops
    }
    scnn["restKeypointsFormat"] = ("each character's six alignment keypoints at rest (exprgen.geometry.character."
                                   "CharacterGeometry.keypoints), [x, y] as fractions of a square render's side: "
                                   "times the side, they are what the face pipeline's crop matrix takes")
    judge = reader("judge", JUDGE_FILE, judge_bytes, list(trained.cmlps) + [primary],
                   "the evaluation's independent reader: random initial weights, every character", image_input)
    geometric = {
        "name": "geometric-baseline",
        "features": list(FEATURES),
        "humanNeutral": np.round(trained.human_space.neutral, 6).tolist(),
        "humanScale": np.round(trained.human_space.scale, 6).tolist(),
        "note": "calibration of `exprgen transfer --method geometric`: the mean features of fer2013-train's "
                "neutral faces and every face's spread (exprgen.geometry.space)",
    }
    update_manifest(models_dir / "manifest.json", networks=[transfer, scnn, judge, geometric])
    return [transfer, scnn, judge, geometric]


def _digest(data: bytes) -> dict:
    return {"sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}


def _summary(history: list[dict]) -> dict:
    """The last epoch's figures."""
    return history[-1] if history else {}
