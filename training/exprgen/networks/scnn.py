"""The Shared CNN (paper section 4.1): the HCNN's network trained on character images, reading each image
against the same character's rest pose.

The SCNN has the HCNN's configuration; it starts from the HCNN's convolution weights (what a face looks
like transfers from humans to characters) and learns new fully connected layers, since its classes are
drawn on other faces. Built here, trained by exprgen.stages.scnn.

Its head reads the difference between the image's pooled features and those of the character at rest
(every rig parameter 0), not the image's features alone. A character's rest face is known without a single
labelled image of it, and what sets a character apart (a robot's round lamp eyes, a fish's wide mouth) is
in both, so the difference is mostly the expression. Reading absolute features, the SCNN took an unseen
character's neutral face for fear (264 of 286 of Bolt's neutral images) because his eyes are larger than
any trained character's; reading against his rest pose it read them as neutral (docs/transfer.md).
"""

from dataclasses import replace

import torch
from torch import nn

from exprgen.networks.hcnn import Hcnn

# The channels of the SCNN's input: the image to read, then the same character's rest pose, aligned alike.
IMAGE_CHANNEL, REST_CHANNEL = 0, 1


def scnn_from_hcnn(hcnn: Hcnn, seed: int, read_size: int | None) -> Hcnn:
    """A new network of the HCNN's configuration, reading its crops at `read_size` (HcnnConfig.read_size), with
    the HCNN's convolution (and batch-norm) weights copied and its fully connected layers freshly initialised
    from `seed`."""
    torch.manual_seed(seed)
    scnn = Hcnn(replace(hcnn.config, read_size=read_size))
    scnn.stages.load_state_dict(hcnn.stages.state_dict())
    return scnn


class RestRelative(nn.Module):
    """An HCNN-like network whose head reads an image's features minus its character's rest pose's.

    Input: (N, 2, H, W), each image (channel IMAGE_CHANNEL) stacked with the crop of the same character at
    rest (channel REST_CHANNEL), both preprocessed alike. Stacked as channels, they go through augmentation
    and mirroring together, so the rest crop stays aligned with the image as it is at inference.
    """

    def __init__(self, network: Hcnn) -> None:
        super().__init__()
        if network.config.in_channels != 1:
            raise ValueError(f"RestRelative: needs a one-channel network, not {network.config.in_channels}")
        self.network = network

    @property
    def config(self):
        """The wrapped network's configuration."""
        return self.network.config

    def forward_features(self, pairs: torch.Tensor) -> torch.Tensor:
        """(N, 2, H, W) image and rest -> (N, widths[-1]) the image's pooled features minus the rest's."""
        n = pairs.shape[0]
        features = self.network.forward_features(pairs.reshape(n * 2, 1, *pairs.shape[2:]))  # (2N, D)
        features = features.view(n, 2, -1)  # (N, [image, rest], D)
        return features[:, IMAGE_CHANNEL] - features[:, REST_CHANNEL]

    def forward_head(self, features: torch.Tensor) -> torch.Tensor:
        """(N, widths[-1]) feature differences -> (N, num_classes) logits."""
        return self.network.forward_head(features)

    def forward(self, pairs: torch.Tensor) -> torch.Tensor:
        return self.forward_head(self.forward_features(pairs))
