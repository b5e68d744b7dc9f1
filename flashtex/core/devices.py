"""Device names as the tensors report them.

``torch.device("cuda")`` is not equal to the ``cuda:0`` a CUDA tensor reports, so comparing a
requested device with a tensor's would move (or copy) data that is already in place.
:func:`concrete` resolves a request to the device a tensor made there would have.

Example:
    >>> concrete("cpu")
    device(type='cpu')
"""

from __future__ import annotations

import torch


def concrete(device: torch.device | str) -> torch.device:
    """The device a tensor made on ``device`` reports (``"cuda"`` -> ``cuda:0``, the current one).

    Raises:
        RuntimeError: the device cannot be used here (e.g. CUDA on a machine without it).
    """
    return torch.empty(0, device=device).device
