"""Small conversions for previews shown while a node runs."""

from __future__ import annotations

import numpy as np
import torch


def to_pil(image: torch.Tensor):
    """(H, W, 3) float display image in [0, 1] -> PIL RGB image."""
    from PIL import Image

    array = (image.detach().clamp(0, 1).cpu().numpy() * 255.0 + 0.5).astype(np.uint8)
    return Image.fromarray(array, "RGB")
