"""Look-at pinhole cameras around the normalised mesh.

Conventions (used by every renderer in :mod:`flashtex`):

* World: right-handed, +Y up, the object's front faces +Z (glTF).
* Azimuth/elevation: the camera sits at
  ``distance * (cos(el) sin(az), sin(el), cos(el) cos(az))`` looking at the origin. Azimuth 0
  is the front view (camera on +Z), azimuth 90 puts the camera on +X, 180 on -Z (back).
  Elevation > 0 is above the equator.
* Camera space is OpenGL's: x right, y up, the camera looks down -z.
* Images: ``(H, W)`` with the origin at the top-left, rows going down; pixel (row i, column j)
  has its centre at ``(j + 0.5, i + 0.5)``. The vertical field of view spans the image height.
* Device: cameras are built where their angles are (the CPU for Python numbers) and moved with
  :meth:`Cameras.to`; :func:`flashtex.render.gbuffer.surface` moves them to the mesh's device.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import torch

from ..core import draws
from ..core.checks import check_shape
from ..core.devices import concrete

CANONICAL_ELEVATIONS_DEG = (0.0, 0.0, 15.0, 15.0)
CANONICAL_AZIMUTHS_DEG = (0.0, 180.0, -75.0, 75.0)
CANONICAL_DISTANCE = 5.0
CANONICAL_FOV_DEG = 30.0


@dataclass(frozen=True)
class Cameras:
    """A batch of N look-at cameras.

    Attributes:
        eye: (N, 3) float32 camera centres in world space.
        world_to_cam: (N, 4, 4) float32 rigid transforms, world -> camera (OpenGL axes).
        fov_deg: (N,) float32 vertical field of view in degrees, in (0, 180).
        azimuth_deg, elevation_deg: (N,) the angles the cameras were made from.
    """

    eye: torch.Tensor
    world_to_cam: torch.Tensor
    fov_deg: torch.Tensor
    azimuth_deg: torch.Tensor
    elevation_deg: torch.Tensor

    def __len__(self) -> int:
        return int(self.eye.shape[0])

    @property
    def device(self) -> torch.device:
        return self.eye.device

    def to(self, device: torch.device | str | None = None, dtype: torch.dtype | None = None) -> Cameras:
        """These cameras with every tensor on ``device`` (and of ``dtype``); ``self`` if already so."""
        device = self.device if device is None else concrete(device)
        dtype = self.eye.dtype if dtype is None else dtype
        if self.eye.device == device and self.eye.dtype == dtype:
            return self
        return Cameras(*(getattr(self, f.name).to(device=device, dtype=dtype) for f in fields(Cameras)))

    def __getitem__(self, idx) -> Cameras:
        if isinstance(idx, int):
            idx = range(len(self))[idx]  # negative indices, and IndexError when out of range

        def pick(t: torch.Tensor) -> torch.Tensor:
            return t[idx : idx + 1] if isinstance(idx, int) else t[idx]

        return Cameras(
            *(
                pick(t)
                for t in (self.eye, self.world_to_cam, self.fov_deg, self.azimuth_deg, self.elevation_deg)
            )
        )

    def focal_px(self, height: int) -> torch.Tensor:
        """(N,) focal length in pixels for an image ``height`` pixels tall."""
        return 0.5 * height / torch.tan(torch.deg2rad(self.fov_deg) * 0.5)

    def project(self, points: torch.Tensor, height: int, width: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Project world points into each camera's image.

        Args:
            points: (P, 3) world points, or (N, P, 3) per camera.
            height, width: image size in pixels.

        Returns:
            ``(xy, depth)``: (N, P, 2) pixel coordinates (x = column, y = row, continuous, top-left
            origin) and (N, P) depth along the viewing direction (positive in front).
        """
        if points.dim() == 2:
            points = points.expand(len(self), -1, -1)
        check_shape("points", points, (len(self), "P", 3))
        r = self.world_to_cam[:, :3, :3]
        t = self.world_to_cam[:, :3, 3]
        pc = torch.einsum("nij,npj->npi", r, points) + t[:, None]
        depth = -pc[..., 2]
        f = self.focal_px(height)[:, None]
        # Pinhole: x_pix = W/2 + f x / depth, y_pix = H/2 - f y / depth (rows go down).
        x = 0.5 * width + f * pc[..., 0] / depth
        y = 0.5 * height - f * pc[..., 1] / depth
        return torch.stack([x, y], dim=-1), depth

    def rays(self, height: int, width: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Primary rays through pixel centres.

        Returns:
            ``(origins, directions)``: (N, H, W, 3) each; directions are unit world vectors and
            ``t`` along them times ``dot(direction, forward)`` is the depth.
        """
        f = self.focal_px(height)
        j = torch.arange(width, dtype=f.dtype, device=f.device) + 0.5
        i = torch.arange(height, dtype=f.dtype, device=f.device) + 0.5
        x = (j[None, None, :] - 0.5 * width) / f[:, None, None]
        y = -(i[None, :, None] - 0.5 * height) / f[:, None, None]
        x, y = torch.broadcast_tensors(x, y)
        d_cam = torch.stack([x, y, -torch.ones_like(x)], dim=-1)
        r = self.world_to_cam[:, :3, :3]
        d = torch.einsum("nji,nhwj->nhwi", r, d_cam)  # R^T d: camera -> world
        d = d / d.norm(dim=-1, keepdim=True)
        return self.eye[:, None, None].expand_as(d), d

    def forward(self) -> torch.Tensor:
        """(N, 3) unit viewing directions in world space."""
        return -self.world_to_cam[:, 2, :3]


def turned_by_pixels(cameras: Cameras, shift_px: torch.Tensor, height: int) -> Cameras:
    """The same cameras turned about their own centres so that their images move by ``shift_px``.

    Args:
        cameras: N cameras.
        shift_px: (N, 2) how far the image content moves, in pixels of an image ``height`` tall
            (x = right, y = down), on the cameras' device. Exact at the image centre; a 30 degree
            view's corners move by at most 4 % more.
        height: the image height the shift is measured in.

    Returns:
        Cameras with the same eyes, angles and field of view and turned ``world_to_cam``: unlike
        an orbit, nothing moves against anything else in the image (no parallax).
    """
    check_shape("shift_px", shift_px, ("N", 2))
    f = cameras.focal_px(height)
    yaw = -torch.atan(shift_px[:, 0] / f)  # about the camera's y axis: + turns the view left
    pitch = -torch.atan(shift_px[:, 1] / f)  # about its x axis: + turns it up
    cy, sy, cp, sp = torch.cos(yaw), torch.sin(yaw), torch.cos(pitch), torch.sin(pitch)
    turn = torch.zeros_like(cameras.world_to_cam)
    one, zero = torch.ones_like(cy), torch.zeros_like(cy)
    rot_y = torch.stack([cy, zero, sy, zero, one, zero, -sy, zero, cy], -1).reshape(-1, 3, 3)
    rot_x = torch.stack([one, zero, zero, zero, cp, -sp, zero, sp, cp], -1).reshape(-1, 3, 3)
    turn[:, :3, :3] = rot_x @ rot_y
    turn[:, 3, 3] = 1.0
    return Cameras(
        cameras.eye, turn @ cameras.world_to_cam, cameras.fov_deg, cameras.azimuth_deg, cameras.elevation_deg
    )


def jittered(
    cameras: Cameras,
    jitter_deg: float,
    generator: torch.Generator,
    pixel_jitter: float = 0.0,
    height: int = 512,
) -> Cameras:
    """The same cameras with azimuth and elevation moved by N(0, jitter_deg) each, then turned so
    that the image moves by U(-pixel_jitter / 2, pixel_jitter / 2) pixels of an image ``height``
    tall along x and y; drawn from the CPU ``generator``, made on the CPU (a few numbers: the
    renderer moves them)."""
    cameras = cameras.to("cpu")
    if jitter_deg > 0:
        noise = draws.normal((len(cameras), 2), generator) * jitter_deg
        cameras = orbited(cameras, noise[:, 0], noise[:, 1])
    if pixel_jitter > 0:
        shift = (draws.rand((len(cameras), 2), generator) - 0.5) * pixel_jitter
        cameras = turned_by_pixels(cameras, shift, height)
    return cameras


def orbited(cameras: Cameras, d_azimuth_deg: torch.Tensor, d_elevation_deg: torch.Tensor) -> Cameras:
    """The cameras carried rigidly round the origin: up by ``d_elevation_deg`` (about the
    horizontal axis across each camera's azimuth), then round +Y by ``d_azimuth_deg``, each (N,).

    A look-at camera stays the look-at camera of its new angles; a camera of a rig (aimed
    anywhere, rolled) keeps its aim and roll relative to the object.
    """
    a = torch.deg2rad(cameras.azimuth_deg)
    axis = torch.stack([-torch.cos(a), torch.zeros_like(a), torch.sin(a)], -1)  # (N, 3)
    t = torch.deg2rad(d_elevation_deg)[:, None, None]
    k = torch.zeros(len(cameras), 3, 3, dtype=a.dtype, device=a.device)
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k = k - k.transpose(1, 2)
    eye3 = torch.eye(3, dtype=a.dtype, device=a.device)
    rise = eye3 + torch.sin(t) * k + (1 - torch.cos(t)) * (k @ k)  # Rodrigues
    y = torch.deg2rad(d_azimuth_deg)
    c, s = torch.cos(y), torch.sin(y)
    zero, one = torch.zeros_like(c), torch.ones_like(c)
    turn = torch.stack([c, zero, s, zero, one, zero, -s, zero, c], -1).reshape(-1, 3, 3)
    rot = turn @ rise
    rot4 = torch.zeros_like(cameras.world_to_cam)
    rot4[:, :3, :3], rot4[:, 3, 3] = rot.transpose(1, 2), 1.0
    eye = torch.einsum("nij,nj->ni", rot, cameras.eye)
    return Cameras(
        eye,
        cameras.world_to_cam @ rot4,
        cameras.fov_deg,
        cameras.azimuth_deg + d_azimuth_deg,
        cameras.elevation_deg + d_elevation_deg,
    )


def look_at(
    eye: torch.Tensor, target: torch.Tensor | None = None, up: tuple = (0.0, 1.0, 0.0)
) -> torch.Tensor:
    """(N, 4, 4) world -> camera transforms for cameras at ``eye`` (N, 3) looking at ``target``.

    Straight up or down views take -Z as the reference for the image's up direction.
    """
    check_shape("eye", eye, ("N", 3))
    target = torch.zeros_like(eye) if target is None else target.expand_as(eye)
    fwd = target - eye
    fwd = fwd / fwd.norm(dim=-1, keepdim=True)
    up_t = eye.new_tensor(up).expand_as(eye)
    right = torch.cross(fwd, up_t, dim=-1)
    degenerate = right.norm(dim=-1, keepdim=True) < 1e-6
    right = torch.where(
        degenerate, torch.cross(fwd, eye.new_tensor([0.0, 0.0, -1.0]).expand_as(eye), dim=-1), right
    )
    right = right / right.norm(dim=-1, keepdim=True)
    true_up = torch.cross(right, fwd, dim=-1)
    m = eye.new_zeros(eye.shape[0], 4, 4)
    m[:, 0, :3], m[:, 1, :3], m[:, 2, :3] = right, true_up, -fwd
    m[:, :3, 3] = -torch.einsum("nij,nj->ni", m[:, :3, :3], eye)
    m[:, 3, 3] = 1.0
    return m


def orbit_cameras(
    azimuth_deg, elevation_deg, distance=CANONICAL_DISTANCE, fov_deg=CANONICAL_FOV_DEG
) -> Cameras:
    """Cameras on a sphere around the origin (angles as in the module docstring).

    Args:
        azimuth_deg, elevation_deg: sequences or tensors of N angles in degrees.
        distance: scalar or N distances from the origin, > 0.
        fov_deg: scalar or N vertical fields of view in degrees.

    Example:
        >>> cams = orbit_cameras([0.0, 90.0], [0.0, 0.0])
        >>> cams.eye.round(decimals=4) + 0.0
        tensor([[0., 0., 5.],
                [5., 0., 0.]])
    """
    az, el = (_angles_tensor(x) for x in (azimuth_deg, elevation_deg))
    if az.shape != el.shape:
        raise ValueError(f"azimuth_deg and elevation_deg need the same length. Got {len(az)} and {len(el)}")
    dist = _angles_tensor(distance, az.device).expand_as(az)
    fov = _angles_tensor(fov_deg, az.device).expand_as(az).clone()
    if not bool((dist > 0).all()):
        raise ValueError("distance must be > 0")
    if not bool(((fov > 0) & (fov < 180)).all()):
        raise ValueError(f"fov_deg must be in (0, 180). Got {fov.tolist()}")
    return orbit_tensors(az, el.to(az.device), dist, fov)


def _angles_tensor(x, device: torch.device | None = None) -> torch.Tensor:
    """float32 1D tensor of ``x``: a tensor keeps its device, numbers go to ``device`` (or the CPU)."""
    if isinstance(x, torch.Tensor):
        return x.to(dtype=torch.float32).reshape(-1)
    return torch.as_tensor(x, dtype=torch.float32, device=device or "cpu").reshape(-1)


def orbit_tensors(az: torch.Tensor, el: torch.Tensor, dist: torch.Tensor, fov: torch.Tensor) -> Cameras:
    """:func:`orbit_cameras` from (N,) float tensors of one device, without its range checks.

    For angles the library draws itself: checking them would read values back from the device
    on every optimisation step. ``dist`` must be > 0 and ``fov`` in (0, 180) degrees.
    """
    a, e = torch.deg2rad(az), torch.deg2rad(el)
    eye = dist[:, None] * torch.stack(
        [torch.cos(e) * torch.sin(a), torch.sin(e), torch.cos(e) * torch.cos(a)], -1
    )
    return Cameras(eye, look_at(eye), fov, az.clone(), el.clone())


def canonical_cameras(
    azimuths_deg=CANONICAL_AZIMUTHS_DEG,
    elevations_deg=CANONICAL_ELEVATIONS_DEG,
    distance: float = CANONICAL_DISTANCE,
    fov_deg: float = CANONICAL_FOV_DEG,
) -> Cameras:
    """The FlashTex reference views: front, back, and two raised side views (docs/design.md)."""
    return orbit_cameras(azimuths_deg, elevations_deg, distance, fov_deg)


def sample_cameras(
    n: int,
    seed: int,
    elevation_std_deg: float = 15.0,
    distance_range: tuple[float, float] = (4.0, 5.0),
    fov_range_deg: tuple[float, float] = (20.0, 30.0),
    max_abs_elevation_deg: float = 80.0,
) -> Cameras:
    """N random training views: azimuth U(0, 360), elevation N(0, std) clipped, distance and fov
    uniform in their ranges. Deterministic for a seed (own generator, global RNG untouched).
    """
    if n < 1:
        raise ValueError(f"n must be >= 1. Got {n}")
    g = torch.Generator().manual_seed(int(seed))
    u = torch.rand(n, 3, generator=g, device="cpu")
    az = 360.0 * u[:, 0]
    el = (torch.randn(n, generator=g, device="cpu") * elevation_std_deg).clamp(
        -max_abs_elevation_deg, max_abs_elevation_deg
    )
    dist = distance_range[0] + (distance_range[1] - distance_range[0]) * u[:, 1]
    fov = fov_range_deg[0] + (fov_range_deg[1] - fov_range_deg[0]) * u[:, 2]
    return orbit_tensors(az, el, dist, fov)


def rotation_y(angle_deg: float, device: torch.device | str = "cpu") -> torch.Tensor:
    """(3, 3) float32 rotation about +Y by ``angle_deg`` (counter-clockwise seen from above)."""
    a = math.radians(angle_deg)
    c, s = math.cos(a), math.sin(a)
    return torch.tensor([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]], device=device)
