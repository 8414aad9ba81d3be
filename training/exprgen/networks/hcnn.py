"""The Human CNN (paper section 4.1, Table 1): a face crop in, seven expression logits out.

Table 1's shape, kept: a stem convolution at full resolution, then stages that each halve the resolution
with a strided convolution and apply a k x k convolution; every convolution is followed by batch
normalisation and ReLU; no max pooling; a global average pool; two fully connected layers; dropout 0.2.

What differs from Table 1, and why (also in models/MODEL_CARD.md):
- 48x48 gray input instead of 256x256: FER2013's size and the face pipeline's crop; 256x256 would cost
  28x the compute on a 2-core CPU for no more detail than the 48x48 source has.
- 3x3 kernels throughout: Table 1's 11x11 and 5x5 kernels at 256x256 cover 2 to 4% of the face; at 48x48
  that is 1 to 2 pixels, so 3x3 is the smallest kernel that keeps their reach (and the stem's 1-channel
  convolution is the slowest layer per multiply on a CPU).
- Widths grow with depth (32 -> 64 -> 128 -> 192) instead of 64 everywhere: at 48x48 most compute is in the
  first stages, so narrow early layers and wide late ones buy accuracy cheaply; 192 keeps the ONNX file
  under 3 MB.
- Four resolutions (48, 24, 12, 6 pixels) instead of six (256 down to 8): the last map is 6x6, near Table
  1's 8x8, before the average pool.
- Downsampling convolutions are 2x2 with stride 2 instead of 1x1: a 1x1 stride-2 convolution reads one
  pixel in four and throws the rest away; 2x2 reads every pixel at the same output size.
- Dropout 0.2 sits on the pooled features and between the FC layers, not after every convolution: dropout
  feeding a batch-normalised layer shifts that layer's variance between training and inference (Li et al.,
  "Understanding the disharmony between dropout and batch normalization", CVPR 2019), and after every
  convolution its masks took a third of a training step's CPU time.
- The hidden FC layer is 128 wide instead of 7: Table 1's 7-wide FC-13 is a bottleneck before FC-14.
HcnnConfig.paper() gives Table 1's widths, kernels, 1x1 downsampling and 7-wide FC-13 (scaled to 48x48).
"""

from dataclasses import asdict, dataclass

import torch
from torch import nn

from exprgen.networks.views import zoom_matrix


@dataclass(frozen=True)
class HcnnConfig:
    """Everything that fixes the HCNN's architecture; checkpoints carry it."""

    image_size: int = 48
    """Side of the face crops the network is given (the face pipeline's, FER2013's)."""
    read_size: int | None = 36
    """Side the convolutions read a crop at: an image_size crop is resized to read_size x read_size (bilinear)
    inside the network, so every graph exported from it resizes too and its clients keep handing over
    image_size crops. None: image_size, as is. A network trained on smaller crops (TrainConfig.small_size)
    reads best a little above their side, since training crops zoom in 1 to 1.25x: trained at 32, it read
    FER2013 test best at 36 (models/MODEL_CARD.md). A side that does not halve exactly loses its last row and
    column where a stride-2 convolution meets an odd side (36: 18, 9, 4), 4 of 36 pixels at the bottom and
    right edges; the mirror image, averaged with the face in the exported graphs, puts that column back."""
    in_channels: int = 1
    widths: tuple[int, ...] = (32, 64, 128, 192)
    """Channels of the stem (first stage) and of each following stage; each stage after the stem halves the
    resolution."""
    kernels: tuple[int, ...] = (3, 3, 3, 3)
    """Kernel of each stage's stride-1 convolutions."""
    depths: tuple[int, ...] = (1, 1, 2, 2)
    """Stride-1 convolutions per stage (Table 1: one). Two in the last two stages: their maps are small (9x9,
    4x4), so the second convolution adds 46% of the multiply-adds and reach where the face's parts meet."""
    downsample_kernel: int = 2
    """Kernel of the stride-2 convolution that opens each stage after the stem (Table 1: 1)."""
    hidden: int = 128
    """Width of the first FC layer (Table 1's FC-13)."""
    num_classes: int = 7
    dropout: float = 0.2
    """Dropout on the pooled features and between the FC layers (not between convolutions: see above)."""

    def __post_init__(self) -> None:
        if not self.widths or not len(self.widths) == len(self.kernels) == len(self.depths):
            raise ValueError(f"HcnnConfig: widths, kernels and depths need one entry per stage: "
                             f"{self.widths}, {self.kernels}, {self.depths}")
        if any(k % 2 == 0 for k in self.kernels):
            raise ValueError(f"HcnnConfig: stride-1 kernels must be odd (same padding): {self.kernels}")
        if self.downsample_kernel not in (1, 2):
            raise ValueError(f"HcnnConfig: downsample_kernel must be 1 or 2 (to halve exactly), "
                             f"not {self.downsample_kernel}")
        if self.image_size % self.size_multiple:
            raise ValueError(f"HcnnConfig: image_size {self.image_size} must halve {len(self.widths) - 1} times")
        if self.read_size is not None and self.read_size < self.size_multiple:
            raise ValueError(f"HcnnConfig: read_size {self.read_size} leaves the last stage no pixel (at least "
                             f"{self.size_multiple})")

    @property
    def size_multiple(self) -> int:
        """What an input's side must be a multiple of: each stage after the stem halves it exactly."""
        return 2 ** (len(self.widths) - 1)

    @classmethod
    def paper(cls) -> "HcnnConfig":
        """Table 1 on a 48x48 input: its kernels, 64 channels throughout, 1x1 stride-2 downsampling, a 7-wide
        FC-13; five resolutions (48 to 3) instead of six."""
        return cls(widths=(64,) * 5, kernels=(11, 5, 5, 3, 3), depths=(1,) * 5, downsample_kernel=1, hidden=7,
                   read_size=None)

    def as_dict(self) -> dict:
        """JSON-ready (lists, not tuples): what checkpoints and the manifest hold."""
        return {key: list(value) if isinstance(value, tuple) else value for key, value in asdict(self).items()}

    @classmethod
    def from_dict(cls, values: dict) -> "HcnnConfig":
        """The inverse of as_dict. A config saved before read_size existed read its crops as they were."""
        values = {"read_size": None, **values}
        return cls(**{key: tuple(value) if isinstance(value, list) else value for key, value in values.items()})


class ConvBlock(nn.Sequential):
    """Convolution, batch normalisation, ReLU: Table 1's unit."""

    def __init__(self, in_channels: int, out_channels: int, kernel: int, stride: int) -> None:
        padding = kernel // 2 if stride == 1 else 0  # stride 2 with kernel <= 2 tiles the input exactly
        super().__init__(
            nn.Conv2d(in_channels, out_channels, kernel, stride, padding, bias=False),  # BN supplies the bias
            nn.BatchNorm2d(out_channels),
            nn.ReLU(inplace=True),
        )


class Stage(nn.Sequential):
    """One resolution: an optional stride-2 convolution in, then `depth` stride-1 convolutions."""

    def __init__(self, in_channels: int, width: int, kernel: int, depth: int, downsample_kernel: int | None) -> None:
        blocks = [ConvBlock(in_channels, width, downsample_kernel, 2)] if downsample_kernel else []
        first = width if downsample_kernel else in_channels
        blocks += [ConvBlock(first if i == 0 else width, width, kernel, 1) for i in range(depth)]
        super().__init__(*blocks)


class Hcnn(nn.Module):
    """The HCNN. Input (N, 1, 48, 48) in [0, 1], equalized (see exprgen.networks.preprocess)."""

    def __init__(self, config: HcnnConfig) -> None:
        super().__init__()
        self.config = config
        c = config
        stem = Stage(c.in_channels, c.widths[0], c.kernels[0], c.depths[0], None)
        self.stages = nn.Sequential(stem, *(
            Stage(previous, width, kernel, depth, c.downsample_kernel)
            for previous, width, kernel, depth in zip(c.widths, c.widths[1:], c.kernels[1:], c.depths[1:])
        ))
        # Not a parameter and not saved: a fixed function of the config, so checkpoints stay as they were.
        self.register_buffer("resize", zoom_matrix(c.image_size, 1.0, c.read_size)
                             if c.read_size not in (None, c.image_size) else None, persistent=False)
        self.pool = nn.AdaptiveAvgPool2d(1)
        self.head = nn.Sequential(
            nn.Dropout(c.dropout),
            nn.Linear(c.widths[-1], c.hidden),
            nn.ReLU(inplace=True),
            nn.Dropout(c.dropout),
            nn.Linear(c.hidden, c.num_classes),
        )

    @property
    def feature_size(self) -> int:
        """Length of forward_features' vector (what the f-CNN concatenates)."""
        return self.config.widths[-1]

    @torch.no_grad()
    def multiply_adds(self, size: int | None = None) -> int:
        """Multiply-adds of one forward pass of one image of side `size` (default: image_size, which the network
        reads at read_size and so counts at read_size), over the convolutions and FC layers (batch norm and
        ReLU are elementwise): what a CPU's time follows once the layers are large enough to keep its vector
        units busy."""
        side = size or self.config.image_size
        total = 0

        def count(layer: nn.Module, _inputs: tuple, output: torch.Tensor) -> None:
            nonlocal total
            if isinstance(layer, nn.Conv2d):
                kernel_h, kernel_w = layer.kernel_size
                total += output.numel() * layer.in_channels // layer.groups * kernel_h * kernel_w
            else:
                total += output.numel() * layer.in_features

        layers = [layer for layer in self.modules() if isinstance(layer, (nn.Conv2d, nn.Linear))]
        hooks = [layer.register_forward_hook(count) for layer in layers]
        training = self.training
        try:
            self.eval()(torch.zeros(1, self.config.in_channels, side, side))
        finally:
            for hook in hooks:
                hook.remove()
            self.train(training)
        return total

    def read(self, images: torch.Tensor) -> torch.Tensor:
        """(N, C, image_size, image_size) crops -> (N, C, read_size, read_size), two matrix products (exported
        as MatMuls). Other sides pass as they are: training hands over crops already scaled to the side it
        trains at (augment_with_flips' `size`)."""
        if self.resize is None:
            return images
        # An exported graph takes image_size crops (exprgen.networks.export); its trace would only warn that a
        # comparison of shapes becomes a constant.
        if not torch.jit.is_tracing() and images.shape[-2:] != (self.config.image_size, self.config.image_size):
            return images
        return self.resize @ images @ self.resize.T

    def forward_features(self, images: torch.Tensor) -> torch.Tensor:
        """(N, C, H, W) images -> (N, widths[-1]) average-pooled features."""
        x = self.stages(self.read(images))  # (N, widths[-1], side / 2^(stages-1), side / 2^(stages-1))
        return self.pool(x).flatten(1)  # (N, widths[-1], 1, 1) -> (N, widths[-1])

    def forward_head(self, features: torch.Tensor) -> torch.Tensor:
        """(N, widths[-1]) features -> (N, num_classes) logits."""
        return self.head(features)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.forward_head(self.forward_features(images))
