"""ONNX export of a trained HCNN, checked against torch, and its entry in models/manifest.json."""

import hashlib
import io
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from torch import nn

from exprgen_core.manifest import expression_classes
from exprgen_core.files import write_atomically
from exprgen_core.manifest import update_manifest
from exprgen.networks.float16 import store_float16, with_float16_weights
from exprgen.networks.hcnn import Hcnn
from exprgen.networks.preprocess import PREPROCESSING
from exprgen.networks.views import FACE_AND_MIRROR, ViewAveraged

NETWORK_NAME = "hcnn"
FILE_NAME = "hcnn.onnx"
INPUT_NAME = "input"
OUTPUT_NAME = "logits"
OPSET = 17
TOLERANCE = 1e-4
HCNN_VIEW_ZOOMS = FACE_AND_MIRROR
"""The views the HCNN's graphs (hcnn.onnx, transfer.onnx's face pass) average: the face and its mirror.
The shipped network read faces zoomed 1.1x into their centre better (FER2013 test 66.2% against 65.1%),
but in the transfer graph they took the unseen Bolt's agreement under issue 4's 85% (84.2%); see
models/MODEL_CARD.md."""
HCNN_VIEW_MIRROR = True
"""Whether those graphs average each view with its mirror image (ViewAveraged's `mirror`)."""


class ExportError(RuntimeError):
    """The exported graph does not compute what the torch model computes."""


def export_onnx(model: Hcnn, path: Path, zooms: tuple[float, ...] | None = HCNN_VIEW_ZOOMS,
                tolerance: float = TOLERANCE, check_batches: int = 4, mirror: bool = HCNN_VIEW_MIRROR) -> bytes:
    """Write the HCNN `model` to `path` as ONNX (see export_checked) and return the file's bytes; the graph
    averages each face's logits over its views at `zooms` and, with `mirror`, their mirror images
    (ViewAveraged), or gives the network's own logits with `zooms` None."""
    c = model.config
    graph = model if zooms is None else ViewAveraged(model, zooms, image_size=c.image_size, mirror=mirror)
    return export_checked(graph, path, (c.in_channels, c.image_size, c.image_size), [OUTPUT_NAME], tolerance,
                          check_batches)


def export_checked(model: nn.Module, path: Path, image_shape: tuple[int, int, int], output_names: list[str],
                   tolerance: float = TOLERANCE, check_batches: int = 4,
                   extra_inputs: dict[str, Callable[[int, torch.Generator], torch.Tensor]] | None = None,
                   float16_weights: bool = True) -> bytes:
    """Write `model` (images (N, *image_shape) in, a tensor or a tuple of them out) to `path` as ONNX, batch
    dimension dynamic, input named INPUT_NAME, and return the file's bytes. `extra_inputs` names the model's
    further inputs, in order, each with a function (batch size, generator) -> a plausible batch of it.

    Before anything is written, onnxruntime runs the graph on `check_batches` random batches (sizes 1 to 50,
    pixels uniform in [0, 1], extra inputs drawn by their functions, a fixed seed) and every output must
    match torch's within `tolerance` (absolute), else ExportError. The model is exported in evaluation mode
    (dropout off, batch norm on its running statistics) and in float32, whatever precision it was trained in;
    with `float16_weights` its weights are rounded to float16 and stored so, half the file
    (exprgen.networks.float16), and torch's side of the check runs the rounded weights.

    The TorchScript-based exporter is used (`dynamo=False`): these plain convolution stacks need nothing the
    torch.export-based one adds, and that one needs the extra `onnxscript` package.
    """
    import onnxruntime

    model = with_float16_weights(model) if float16_weights else model.eval().float()
    extra_inputs = extra_inputs or {}
    input_names = [INPUT_NAME, *extra_inputs]

    def batch(size: int, generator: torch.Generator) -> tuple[torch.Tensor, ...]:
        images = torch.rand(size, *image_shape, generator=generator)
        return (images, *(draw(size, generator) for draw in extra_inputs.values()))

    example = batch(1, torch.Generator().manual_seed(0))
    buffer = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # the notice that dynamo=True is the new default
        torch.onnx.export(
            model, example, buffer, dynamo=False, opset_version=OPSET,
            input_names=input_names, output_names=output_names,
            dynamic_axes={name: {0: "batch"} for name in [*input_names, *output_names]},
        )
    onnx_bytes = store_float16(buffer.getvalue()) if float16_weights else buffer.getvalue()

    session = onnxruntime.InferenceSession(onnx_bytes, providers=["CPUExecutionProvider"])
    generator = torch.Generator().manual_seed(0)
    for size in np.linspace(1, 50, check_batches).astype(int):
        inputs = batch(int(size), generator)
        with torch.no_grad():
            expected = model(*inputs)
        expected = [expected] if isinstance(expected, torch.Tensor) else list(expected)
        actual = session.run(output_names, {name: value.numpy() for name, value in zip(input_names, inputs)})
        for name, want, got in zip(output_names, expected, actual):
            error = float(np.abs(got - want.numpy()).max())
            if error > tolerance:
                raise ExportError(f"export_checked: onnxruntime and torch differ by {error:.2e} (> {tolerance:g}) "
                                  f"in {name!r} on a batch of {size}")
    write_atomically(path, onnx_bytes)
    return onnx_bytes


def manifest_entry(model: Hcnn, onnx_bytes: bytes, checkpoint: dict) -> dict:
    """What models/manifest.json says about the exported HCNN: file, tensors, preprocessing, how it was made."""
    c = model.config
    history = checkpoint["history"]
    return {
        "name": NETWORK_NAME,
        "file": FILE_NAME,
        "sha256": hashlib.sha256(onnx_bytes).hexdigest(),
        "bytes": len(onnx_bytes),
        "inputs": [{"name": INPUT_NAME, "shape": ["batch", c.in_channels, c.image_size, c.image_size],
                    "dtype": "float32"}],
        "outputs": [{"name": OUTPUT_NAME, "shape": ["batch", c.num_classes], "dtype": "float32"}],
        "preprocessing": PREPROCESSING,
        "classes": list(expression_classes()),
        "architecture": c.as_dict(),
        "training": {
            "command": checkpoint["command"],
            "data": list(checkpoint["train_config"]["train_sets"]),
            "epochs": len(history),
            "seconds": history[-1]["seconds"],
        },
    }


def publish(model: Hcnn, checkpoint: dict, models_dir: Path) -> tuple[Path, dict]:
    """Export to models_dir/hcnn.onnx and record it in models_dir/manifest.json (other entries kept)."""
    path = models_dir / FILE_NAME
    onnx_bytes = export_onnx(model, path)
    entry = manifest_entry(model, onnx_bytes, checkpoint)
    update_manifest(models_dir / "manifest.json", networks=[entry])
    return path, entry
