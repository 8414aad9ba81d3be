"""The exported networks at work, in onnxruntime, the way the browser runs them: what `exprgen transfer`,
`exprgen perceive` and the evaluation call.

    networks = TransferNetworks.load()
    result = networks.transfer(crops, geometry)  # (N, 48, 48) uint8 aligned faces, (N, F) their features
    result.expression                      # (N, 7) probabilities
    result.rigs["mira"]                    # (N, 29) in mira's parameter order
    networks.perceive(character_crops, "bolt")  # (N, 7) the SCNN's probabilities, against Bolt's rest pose
"""

import base64
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exprgen_core.errors import UserError
from exprgen.geometry.features import FEATURES
from exprgen_core.manifest import read_manifest
from exprgen.networks.export import INPUT_NAME
from exprgen_core.paths import MODELS_DIR
from exprgen.networks.preprocess import network_input, pair_input

BATCH = 256


@dataclass(frozen=True)
class TransferResult:
    expression: np.ndarray  # (N, classes) probabilities
    rigs: dict[str, np.ndarray]  # character -> (N, parameters)


def _softmax(logits: np.ndarray) -> np.ndarray:
    shifted = np.exp(logits - logits.max(1, keepdims=True))
    return shifted / shifted.sum(1, keepdims=True)


class TransferNetworks:
    """transfer.onnx, scnn.onnx and judge.onnx in onnxruntime sessions, described by the manifest."""

    def __init__(self, models_dir: Path = MODELS_DIR, threads: int = 1) -> None:
        import onnxruntime

        self.models_dir = models_dir
        self.manifest = read_manifest(models_dir / "manifest.json")
        self.classes = tuple(self.manifest["classes"])
        self.entries = {entry["name"]: entry for entry in self.manifest.get("networks", [])}
        missing = [name for name in ("transfer", "scnn", "judge") if name not in self.entries]
        if missing:
            raise UserError(f"{models_dir}/manifest.json lists no {', '.join(missing)} network; run "
                            "`exprgen train all` (it exports them)")
        settings = onnxruntime.SessionOptions()
        settings.intra_op_num_threads = threads
        settings.inter_op_num_threads = 1
        settings.log_severity_level = 3
        self._sessions = {
            name: onnxruntime.InferenceSession(str(models_dir / self.entries[name]["file"]), settings,
                                               providers=["CPUExecutionProvider"])
            for name in ("transfer", "scnn", "judge")
        }
        outputs = self.entries["transfer"]["outputs"]
        self.rig_outputs = {o["character"]: o["name"] for o in outputs if "character" in o}
        self.parameters = {o["character"]: o["parameters"] for o in outputs if "character" in o}
        self.primary = self.entries["transfer"]["primary"]
        expressiveness = next((i for i in self.entries["transfer"]["inputs"] if i["name"] == "expressiveness"), None)
        if expressiveness is None:
            raise UserError(f"{models_dir}/manifest.json's transfer network takes no expressiveness; run "
                            "`exprgen train all` to export it again")
        self.expressiveness_range = tuple(expressiveness["range"])
        size = self.entries["scnn"]["inputs"][0]["shape"][-1]
        self.rest_crops = {name: np.frombuffer(base64.b64decode(data), dtype=np.uint8).reshape(size, size)
                           for name, data in self.entries["scnn"].get("restCrops", {}).items()}

    @classmethod
    def load(cls, models_dir: Path = MODELS_DIR, threads: int = 1) -> "TransferNetworks":
        return cls(models_dir, threads)

    def _run(self, name: str, images: np.ndarray, outputs: list[str], **extra: np.ndarray) -> list[np.ndarray]:
        """`name`'s outputs for (N, ...) float32 network `images` and extra inputs, BATCH at a time."""
        inputs = {INPUT_NAME: images, **extra}
        parts = [self._sessions[name].run(outputs, {key: value[i:i + BATCH] for key, value in inputs.items()})
                 for i in range(0, len(images), BATCH)]
        return [np.concatenate([part[k] for part in parts]) for k in range(len(outputs))]

    def transfer(self, crops: np.ndarray, geometry: np.ndarray, expressiveness: float = 1.0) -> TransferResult:
        """(N, 48, 48) uint8 aligned face crops (not equalized) and the faces' (N, F) geometric features
        (exprgen.geometry.features, from their face-mesh landmarks) -> expression probabilities and every
        rig. `expressiveness` multiplies the primary's rig before the secondaries are made from it (1: the
        recipe's strength; from 0 to the manifest's range)."""
        geometry = np.asarray(geometry, dtype=np.float32)
        if geometry.shape != (len(crops), len(FEATURES)):
            raise ValueError(f"TransferNetworks.transfer: geometry must be ({len(crops)}, {len(FEATURES)}), one "
                             f"row of features per crop, not {geometry.shape}")
        self.check_expressiveness(expressiveness)
        names = list(self.rig_outputs)
        expression, *rigs = self._run("transfer", network_input(crops).numpy(),
                                      ["expression", *(self.rig_outputs[n] for n in names)], geometry=geometry,
                                      expressiveness=np.full((len(crops), 1), expressiveness, dtype=np.float32))
        return TransferResult(expression, dict(zip(names, rigs)))

    def check_expressiveness(self, value: float) -> None:
        """UserError unless `value` is in the transfer network's expressiveness range."""
        low, high = self.expressiveness_range
        if not low <= value <= high:
            raise UserError(f"expressiveness must be from {low:g} to {high:g} (1 is the trained strength), not "
                            f"{value:g}")

    def perceive(self, crops: np.ndarray, rest: str | np.ndarray, reader: str = "scnn") -> np.ndarray:
        """(N, 48, 48) uint8 aligned crops of one character -> (N, classes) probabilities of `reader`.

        The SCNN reads them against the character's rest pose: `rest` names a shipped character (its crop
        is in the manifest) or is a (48, 48) uint8 crop of the character at rest, aligned as the crops are.
        The judge reads the crops alone."""
        if reader == "judge":
            (logits,) = self._run(reader, network_input(crops).numpy(), ["logits"])
            return _softmax(logits)
        if isinstance(rest, str):
            if rest not in self.rest_crops:
                raise UserError(f"the SCNN has no rest crop of {rest!r} (known: {', '.join(self.rest_crops)}); "
                                "pass the character's own rest-pose crop, or run `exprgen train all`")
            rest = self.rest_crops[rest]
        rest = np.asarray(rest)
        if rest.shape != crops.shape[1:] or rest.dtype != np.uint8:
            raise ValueError(f"TransferNetworks.perceive: rest must be a {crops.shape[1:]} uint8 crop like the "
                             f"crops, not {rest.shape} {rest.dtype}")
        (logits,) = self._run(reader, pair_input(crops, rest).numpy(), ["logits"])
        return _softmax(logits)

    def rig_dict(self, character: str, rig: np.ndarray) -> dict[str, float]:
        """One rig vector as {parameter: value}, rounded for printing."""
        return {name: round(float(value), 4) for name, value in zip(self.parameters[character], rig)}
