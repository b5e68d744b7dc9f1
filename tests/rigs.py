"""Cameras for rig tests: a file frame unlike normalised space, and cameras no orbit makes."""

from __future__ import annotations

import numpy as np
import torch

from flashtex.render.cameras import Cameras, look_at

# A file frame unlike normalised space: scaled by 3, turned (a Z-up file), moved.
TURN = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
TO_WORLD = np.eye(4)
TO_WORLD[:3, :3], TO_WORLD[:3, 3] = 3.0 * TURN, [1.5, -2.0, 0.25]


def odd_cameras() -> Cameras:
    """Cameras no orbit makes: aimed off the centre, rolled, at other distances and fields of view."""
    eye = torch.tensor([[0.3, 0.4, 3.5], [-6.0, 1.0, -1.0], [2.0, -2.5, 2.0]])
    target = torch.tensor([[0.2, -0.1, 0.0], [0.0, 0.3, 0.1], [-0.2, 0.0, 0.0]])
    w2c = torch.cat([look_at(eye[i : i + 1], target[i : i + 1], up) for i, up in
                     enumerate([(0.0, 1.0, 0.0), (0.3, 1.0, 0.2), (1.0, 0.2, 0.0)])])  # fmt: skip
    fov = torch.tensor([40.0, 18.0, 27.5])
    dist = eye.norm(dim=-1)
    az, el = torch.rad2deg(torch.atan2(eye[:, 0], eye[:, 2])), torch.rad2deg(torch.asin(eye[:, 1] / dist))
    return Cameras(eye, w2c, fov, az, el)


def joined(*batches: Cameras) -> Cameras:
    """One batch of the cameras of ``batches``, in order."""
    names = ("eye", "world_to_cam", "fov_deg", "azimuth_deg", "elevation_deg")
    return Cameras(*(torch.cat([getattr(b, n) for b in batches]) for n in names))


def artist_cameras() -> Cameras:
    """Six cameras round the object as an artist might set them in Blender: each at its own
    distance and field of view, aimed a little off the centre, some rolled, two straight down and up."""
    eye = torch.tensor([[0.0, 0.5, 4.5], [5.5, 0.3, 0.2], [0.2, -0.4, -6.0], [-3.4, 0.6, 0.3],
                        [0.3, 5.0, 0.4], [0.2, -6.5, 0.3]])  # fmt: skip
    target = torch.tensor([[0.1, -0.05, 0.0], [0.0, 0.1, -0.1], [-0.1, 0.0, 0.0], [0.0, 0.0, 0.1],
                           [0.05, 0.0, 0.0], [0.0, 0.0, -0.05]])  # fmt: skip
    ups = [
        (0.1, 1.0, 0.0),
        (0.0, 1.0, 0.2),
        (-0.2, 1.0, 0.0),
        (0.0, 1.0, 0.0),
        (0.0, 0.0, -1.0),
        (0.0, 0.0, 1.0),
    ]
    w2c = torch.cat(
        [look_at(eye[i : i + 1], target[i : i + 1], tuple(map(float, up))) for i, up in enumerate(ups)]
    )
    fov = torch.tensor([30.0, 25.0, 22.0, 34.0, 24.0, 20.0])
    dist = eye.norm(dim=-1)
    az, el = torch.rad2deg(torch.atan2(eye[:, 0], eye[:, 2])), torch.rad2deg(torch.asin(eye[:, 1] / dist))
    return Cameras(eye, w2c, fov, az, el)
