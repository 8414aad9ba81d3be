"""The Shared CNN (paper section 4.1): the HCNN's network trained on character images.

The SCNN has the HCNN's configuration; it starts from the HCNN's convolution weights (what a face looks
like transfers from humans to characters) and learns new fully connected layers, since its classes are
drawn on other faces. Built here, trained by exprgen.transfer.scnn_stage.
"""

import torch

from exprgen.networks.hcnn import Hcnn


def scnn_from_hcnn(hcnn: Hcnn, seed: int) -> Hcnn:
    """A new network of the HCNN's configuration with its convolution (and batch-norm) weights copied and its
    fully connected layers freshly initialised from `seed`."""
    torch.manual_seed(seed)
    scnn = Hcnn(hcnn.config)
    scnn.stages.load_state_dict(hcnn.stages.state_dict())
    return scnn
