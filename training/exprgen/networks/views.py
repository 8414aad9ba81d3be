"""Test-time views inside the exported graphs: a network's outputs averaged over each face, zoomed into its
centre, and its mirror image.

    ViewAveraged(model)                          # the face and its mirror (every shipped graph)
    ViewAveraged(model, zooms=(1.15,))           # the face zoomed 1.15x and its mirror
    ViewAveraged(model, (1.15,), mirror=False)   # the face zoomed 1.15x alone: half the network runs

Flips and zoomed-in crops are the HCNN's training augmentation (crops of 1/1.25 to the whole side), so every
view is a face the network knows. The views live inside the exported graph, so every client (Python, the
browser) gets them without code of its own, and they batch with the face: one network run.

A zoom is a fixed bilinear resampling, written as two matrix products (A @ image @ A.T, zoom_matrix) rather
than grid_sample: the ONNX graph stays plain MatMuls that onnxruntime and onnxruntime-web run alike.
"""

import torch
from torch import nn

FACE_AND_MIRROR = (1.0,)


def zoom_matrix(size: int, zoom: float, out_size: int | None = None) -> torch.Tensor:
    """(out_size, size) matrix A such that A @ image @ A.T is the (size, size) image zoomed `zoom` times into its
    centre and sampled at (out_size, out_size) (default: size) as F.grid_sample samples it (bilinear,
    align_corners=False, border padding); with zoom 1, as F.interpolate resizes (bilinear, align_corners=False)."""
    if zoom < 1:
        raise ValueError(f"zoom_matrix: zoom must be at least 1 (zooming out would need padding), not {zoom}")
    out_size = out_size or size
    centres = (2 * torch.arange(out_size, dtype=torch.float64) + 1) / out_size - 1  # output pixels, in [-1, 1]
    source = ((centres / zoom + 1) * size - 1) / 2  # where each output pixel reads the input, in pixels
    source = source.clamp(0, size - 1)
    low = source.floor().long().clamp(max=size - 2)
    weight = source - low  # of the pixel after `low`
    matrix = torch.zeros(out_size, size, dtype=torch.float64)
    rows = torch.arange(out_size)
    matrix[rows, low] = 1 - weight
    matrix[rows, low + 1] += weight
    return matrix.float()


class ViewAveraged(nn.Module):
    """A network's outputs averaged over each face zoomed by each of `zooms` and, with `mirror`, the mirror
    image of each.

    `permutation` reorders a mirror's outputs first where they have a left and a right (a rig's _L and _R
    controls; without mirrors it has nothing to reorder). Face and mirror (zooms (1.0,)) gained the CPU
    recipe's HCNN 0.6 points on FER2013 test (64.5% to 65.1%) for twice a sub-millisecond network. Without
    the mirror a graph runs the network once a zoom, for a tight latency budget (a deeper network on a CPU
    without AVX-512): a zoomed view alone kept most of what the zoom and its mirror gave (models/MODEL_CARD.md,
    "Tried").
    """

    def __init__(self, model: nn.Module, zooms: tuple[float, ...] = FACE_AND_MIRROR,
                 permutation: list[int] | None = None, image_size: int = 48, mirror: bool = True) -> None:
        super().__init__()
        if not zooms:
            raise ValueError("ViewAveraged: needs at least one zoom (1.0: the face as it is)")
        self.model = model
        self.zooms = tuple(zooms)
        self.permutation = permutation
        self.mirror = mirror
        for index, zoom in enumerate(self.zooms):
            if zoom != 1.0:
                self.register_buffer(f"zoom_{index}", zoom_matrix(image_size, zoom), persistent=False)

    def views(self, images: torch.Tensor) -> torch.Tensor:
        """(N, C, H, W) -> (V * N, C, H, W): each zoom's faces, then (with mirror) their mirrors; V is
        len(zooms), twice that with mirror."""
        zoomed = [images if zoom == 1.0 else self.get_buffer(f"zoom_{i}") @ images @ self.get_buffer(f"zoom_{i}").T
                  for i, zoom in enumerate(self.zooms)]
        faces = torch.cat(zoomed)  # (len(zooms) * N, C, H, W)
        return torch.cat([faces, faces.flip(-1)]) if self.mirror else faces

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        n, count = images.shape[0], len(self.zooms)
        outputs = self.model(self.views(images))  # (V * N, outputs)
        if self.mirror:
            faces, mirrors = outputs[:count * n], outputs[count * n:]
            if self.permutation is not None:
                mirrors = mirrors[:, self.permutation]
            outputs = torch.cat([faces, mirrors])
        return outputs.view(-1, n, outputs.shape[-1]).mean(0)  # (V, N, outputs) averaged over the views
