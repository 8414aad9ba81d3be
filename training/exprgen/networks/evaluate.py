"""Evaluation of the exported HCNN (the ONNX file clients run) on every test set, for the report.

Accuracy per class is the share of a class's images given that class (the diagonal of the row-normalised
confusion matrix), as in the paper's Table 2.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exprgen.data.expressions import load_faces
from exprgen_core.errors import UserError
from exprgen.networks.export import INPUT_NAME, OUTPUT_NAME
from exprgen.networks.preprocess import equalize, to_tensor

BATCH = 500


@dataclass(frozen=True)
class EvaluationSet:
    key: str
    source: str  # a data set of exprgen.data.expressions
    file_mark: str | None  # only the files whose name contains this
    description: str


EVALUATION_SETS = (
    EvaluationSet("fer2013-test-equalized", "fer2013-test-equalized", None,
                  "FER2013 PublicTest + PrivateTest, equalized by the uploader (like the train split)"),
    EvaluationSet("fer2013-private-equalized", "fer2013-test-equalized", "PrivateTest_",
                  "FER2013 PrivateTest only (never looked at while training)"),
    EvaluationSet("fer2013-public-equalized", "fer2013-test-equalized", "PublicTest_",
                  "FER2013 PublicTest only (the validation split watched while training)"),
    EvaluationSet("fer2013-test-raw", "fer2013-test", None,
                  "FER2013 PublicTest + PrivateTest as published, equalized by ExprGen's preprocessing"),
    EvaluationSet("ckplus-test", "ckplus-test", None,
                  "CK+ held-out subjects (ck48: three peak frames a sequence, no neutral); the other subjects "
                  "are trained on"),
    EvaluationSet("effectnet-test", "effectnet-test", None,
                  "in-the-wild colour faces on black (AffectNet-like), gray 48x48: the test split of the set "
                  "whose train split is trained on, framed unlike FER2013"),
)


@dataclass(frozen=True)
class Evaluation:
    set: EvaluationSet
    confusion: np.ndarray  # (classes, classes) counts, rows true, columns predicted

    @property
    def images(self) -> int:
        return int(self.confusion.sum())

    @property
    def accuracy(self) -> float:
        return float(np.trace(self.confusion) / self.confusion.sum())

    @property
    def per_class(self) -> list[float | None]:
        """Accuracy per true class; None for a class the set has no images of (CK+ has no neutral)."""
        totals = self.confusion.sum(axis=1)
        return [float(self.confusion[i, i] / t) if t else None for i, t in enumerate(totals)]

    def as_dict(self, classes: tuple[str, ...]) -> dict:
        return {
            "set": self.set.key,
            "description": self.set.description,
            "images": self.images,
            "accuracy": round(self.accuracy, 4),
            "perClass": {name: None if a is None else round(a, 4) for name, a in zip(classes, self.per_class)},
            "confusion": self.confusion.tolist(),
        }


def onnx_logits(model_path: Path, images: np.ndarray, threads: int | None = None) -> np.ndarray:
    """(N, 48, 48) uint8 crops -> (N, classes) logits from the ONNX model, after the shared preprocessing."""
    import onnxruntime

    if not model_path.is_file():
        raise UserError(f"{model_path} does not exist; `exprgen export hcnn` writes it")
    options = onnxruntime.SessionOptions()
    if threads:
        options.intra_op_num_threads = threads
    session = onnxruntime.InferenceSession(str(model_path), options, providers=["CPUExecutionProvider"])
    inputs = to_tensor(equalize(images)).numpy()
    return np.concatenate([
        session.run([OUTPUT_NAME], {INPUT_NAME: inputs[i:i + BATCH]})[0] for i in range(0, len(inputs), BATCH)
    ])


def evaluate_model(model_path: Path, classes: tuple[str, ...],
                   sets: tuple[EvaluationSet, ...] = EVALUATION_SETS) -> list[Evaluation]:
    """The confusion matrix of the ONNX model on each set."""
    results = []
    for evaluation_set in sets:
        faces = load_faces(evaluation_set.source)
        if evaluation_set.file_mark:
            faces = faces.where_file_contains(evaluation_set.file_mark)
        predicted = onnx_logits(model_path, faces.images).argmax(axis=1)
        confusion = np.zeros((len(classes), len(classes)), dtype=np.int64)
        np.add.at(confusion, (faces.labels, predicted), 1)
        results.append(Evaluation(evaluation_set, confusion))
    return results
