"""Forward kinematics of the humanoid in torch (differentiable; float32 or float64).

Same conventions as the MJCF and Newton: each non-root body rotates by its three
hinges x, y, z in order, R_local = Rx Ry Rz, about its origin at the parent offset.
"""

from __future__ import annotations

import functools

import numpy as np
import torch

from farm_warp import skeleton as sk
from farm_warp.motion import rotations as rot


def forward_kinematics(
    root_pos: torch.Tensor, root_quat: torch.Tensor, joint_q: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """(..., 3), (..., 4 xyzw), (..., 69) -> body positions (..., 24, 3), rotations (..., 24, 4)."""
    offsets = torch.as_tensor(sk.OFFSET_ARRAY, dtype=root_pos.dtype, device=root_pos.device)
    local = rot.from_euler_xyz(joint_q.reshape(*joint_q.shape[:-1], sk.NUM_JOINTS, 3))
    pos = [root_pos]
    quat = [rot.normalize(root_quat)]
    for i in range(1, sk.NUM_BODIES):
        p = sk.PARENTS[i]
        pos.append(pos[p] + rot.rotate(quat[p], offsets[i].expand_as(root_pos)))
        quat.append(rot.multiply(quat[p], local[..., i - 1, :]))
    return torch.stack(pos, dim=-2), torch.stack(quat, dim=-2)


def local_rotations(body_quat: torch.Tensor) -> torch.Tensor:
    """Body world rotations (..., 24, 4) -> each non-root body's rotation relative to its parent (..., 23, 4)."""
    parents = torch.tensor(sk.PARENTS[1:], device=body_quat.device)
    return rot.multiply(rot.conjugate(body_quat[..., parents, :]), body_quat[..., 1:, :])


@functools.lru_cache(maxsize=1)
def _surface() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    bodies, points, radii = [], [], []
    for b, name in enumerate(sk.BODY_NAMES):
        p, r = sk.body_surface_points(name)
        bodies += [b] * len(p)
        points.append(p)
        radii.append(r)
    return np.array(bodies), np.concatenate(points), np.concatenate(radii)


def lowest_point(body_pos: torch.Tensor, body_quat: torch.Tensor, bodies: list[int] | None = None) -> torch.Tensor:
    """Lowest z of the humanoid's shapes (boxes and capsules) per pose: (..., 24, 3/4) -> (...)."""
    index, points, radii = _surface()
    if bodies is not None:
        keep = np.isin(index, bodies)
        index, points, radii = index[keep], points[keep], radii[keep]
    idx = torch.as_tensor(index, device=body_pos.device)
    pts = torch.as_tensor(points, dtype=body_pos.dtype, device=body_pos.device)
    rad = torch.as_tensor(radii, dtype=body_pos.dtype, device=body_pos.device)
    world = body_pos[..., idx, :] + rot.rotate(body_quat[..., idx, :], pts.expand(*body_pos.shape[:-2], -1, -1))
    return (world[..., 2] - rad).amin(dim=-1)


FOOT_BODIES = [sk.BODY_NAMES.index(n) for n in ("L_Ankle", "L_Toe", "R_Ankle", "R_Toe")]
