"""Float16 weight storage for the exported graphs: half the download, the same float32 arithmetic.

    rounded = with_float16_weights(model)        # batch norm folded, weights rounded to float16 (torch)
    onnx_bytes = store_float16(onnx_bytes)       # float16-exact initializers stored as float16 + Cast

The browser downloads every network before it can read a face, and the weights are nearly all of each
file. Rounding a weight to float16 changes it by at most 1/2048 of itself (the deeper network of
models/MODEL_CARD.md reached its 69.0% on FER2013 test through float16 weights); storing them as float16
with a Cast to float32 keeps every computation in float32, so onnxruntime's kernels, speed and agreement
with torch stay as they were.
export_checked rounds the torch model first, so its check (onnxruntime against torch within 1e-4) compares
the graph with the very weights it stores.
"""

import copy

import numpy as np
import onnx
import torch
from onnx import helper, numpy_helper
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

SMALLEST_STORED = 64
"""Initializers with fewer elements stay float32: a Cast node costs more than their bytes save."""


def with_float16_weights(model: nn.Module) -> nn.Module:
    """A copy of `model` in evaluation mode whose batch norms are folded into the convolutions before them
    and whose convolution and linear weights are rounded to float16 (and kept as float32 tensors).

    Folding first matters: a batch norm scales its convolution's weights, so rounding before the fold would
    not give float16-exact weights in the graph (the ONNX exporter folds batch norm the same way)."""
    folded = _fold_batch_norms(copy.deepcopy(model).eval().float())
    with torch.no_grad():
        for module in folded.modules():
            if isinstance(module, (nn.Conv2d, nn.Linear)):
                module.weight.copy_(module.weight.half().float())
    return folded


def _fold_batch_norms(model: nn.Module) -> nn.Module:
    """Every (Conv2d, BatchNorm2d) pair that follows one another in a Sequential becomes the fused Conv2d
    and an Identity, in place."""
    for module in model.modules():
        if not isinstance(module, nn.Sequential):
            continue
        children = list(module.named_children())
        for (conv_name, conv), (norm_name, norm) in zip(children, children[1:]):
            if isinstance(conv, nn.Conv2d) and isinstance(norm, nn.BatchNorm2d):
                setattr(module, conv_name, fuse_conv_bn_eval(conv, norm))
                setattr(module, norm_name, nn.Identity())
    return model


def round_to_float16(onnx_bytes: bytes) -> bytes:
    """The same graph with every float32 initializer of at least SMALLEST_STORED elements rounded to the
    nearest float16 (still float32), for a graph made elsewhere (the face networks, converted from TFLite)
    whose weights store_float16 should then store as float16; a loss to measure, unlike torch's rounding of
    weights that export_checked compares again."""
    graph_model = onnx.load_from_string(onnx_bytes)
    for initializer in graph_model.graph.initializer:
        values = numpy_helper.to_array(initializer)
        if values.dtype == np.float32 and values.size >= SMALLEST_STORED:
            rounded = values.astype(np.float16).astype(np.float32)
            initializer.CopyFrom(numpy_helper.from_array(rounded, initializer.name))
    return graph_model.SerializeToString()


def store_float16(onnx_bytes: bytes) -> bytes:
    """The same graph with every float32 initializer of at least SMALLEST_STORED elements whose values are
    exactly float16 stored as float16, and a Cast back to float32 under its old name; the rest untouched."""
    graph_model = onnx.load_from_string(onnx_bytes)
    graph = graph_model.graph
    kept, casts = [], []
    for initializer in graph.initializer:
        values = numpy_helper.to_array(initializer)
        halves = values.astype(np.float16) if values.dtype == np.float32 else None
        if halves is None or values.size < SMALLEST_STORED or not np.array_equal(halves.astype(np.float32), values):
            kept.append(initializer)
            continue
        stored = f"{initializer.name}_float16"
        kept.append(numpy_helper.from_array(halves, stored))
        casts.append(helper.make_node("Cast", [stored], [initializer.name], to=onnx.TensorProto.FLOAT,
                                      name=f"{stored}_cast"))
    del graph.initializer[:]
    graph.initializer.extend(kept)
    nodes = casts + list(graph.node)  # the casts first: nodes are stored in topological order
    del graph.node[:]
    graph.node.extend(nodes)
    onnx.checker.check_model(graph_model)
    return graph_model.SerializeToString()
