"""The exported networks at work, in onnxruntime, the way the browser runs them: what `exprgen transfer`,
`exprgen perceive` and the evaluation call.

    networks = TransferNetworks.load()
    result = networks.transfer(crops, geometry)  # (N, 48, 48) uint8 aligned faces, (N, F) their features
    result.expression                      # (N, 7) probabilities
    result.rigs["mira"]                    # (N, 29) in mira's parameter order
    networks.perceive(character_crops)     # (N, 7) the SCNN's probabilities
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exprgen.errors import UserError
from exprgen.geometry.features import FEATURES
from exprgen.manifest import read_manifest
from exprgen.networks.export import INPUT_NAME
from exprgen.paths import MODELS_DIR
from exprgen.transfer.data import network_input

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

    @classmethod
    def load(cls, models_dir: Path = MODELS_DIR, threads: int = 1) -> "TransferNetworks":
        return cls(models_dir, threads)

    def _run(self, name: str, crops: np.ndarray, outputs: list[str], **extra: np.ndarray) -> list[np.ndarray]:
        inputs = {INPUT_NAME: network_input(crops).numpy(), **extra}
        parts = [self._sessions[name].run(outputs, {key: value[i:i + BATCH] for key, value in inputs.items()})
                 for i in range(0, len(crops), BATCH)]
        return [np.concatenate([part[k] for part in parts]) for k in range(len(outputs))]

    def transfer(self, crops: np.ndarray, geometry: np.ndarray) -> TransferResult:
        """(N, 48, 48) uint8 aligned face crops (not equalized) and the faces' (N, F) geometric features
        (exprgen.geometry.features, from their face-mesh landmarks) -> expression probabilities and every
        rig."""
        geometry = np.asarray(geometry, dtype=np.float32)
        if geometry.shape != (len(crops), len(FEATURES)):
            raise ValueError(f"TransferNetworks.transfer: geometry must be ({len(crops)}, {len(FEATURES)}), one "
                             f"row of features per crop, not {geometry.shape}")
        names = list(self.rig_outputs)
        expression, *rigs = self._run("transfer", crops, ["expression", *(self.rig_outputs[n] for n in names)],
                                      geometry=geometry)
        return TransferResult(expression, dict(zip(names, rigs)))

    def perceive(self, crops: np.ndarray, reader: str = "scnn") -> np.ndarray:
        """(N, 48, 48) uint8 aligned character crops -> (N, classes) probabilities of `reader` (scnn or judge)."""
        (logits,) = self._run(reader, crops, ["logits"])
        return _softmax(logits)

    def rig_dict(self, character: str, rig: np.ndarray) -> dict[str, float]:
        """One rig vector as {parameter: value}, rounded for printing."""
        return {name: round(float(value), 4) for name, value in zip(self.parameters[character], rig)}
