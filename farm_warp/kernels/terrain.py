"""Terrain height lookups and the terrain observation."""

from __future__ import annotations

import warp as wp

from farm_warp.kernels.math import heading_quat


@wp.struct
class HeightGrid:
    """A height field: heights[r, c] at x = x0 + c * spacing, y = y0 + r * spacing; 0 outside."""

    heights: wp.array2d[float]
    x0: float
    y0: float
    spacing: float


@wp.func
def terrain_height(grid: HeightGrid, x: float, y: float):
    """Bilinear height at (x, y); the ground plane (z = 0) beyond the grid."""
    nrow = grid.heights.shape[0]
    ncol = grid.heights.shape[1]
    if nrow < 2:
        return 0.0
    u = (x - grid.x0) / grid.spacing
    v = (y - grid.y0) / grid.spacing
    if u < 0.0 or v < 0.0 or u > float(ncol - 1) or v > float(nrow - 1):
        return 0.0
    c0 = wp.min(int(u), ncol - 2)
    r0 = wp.min(int(v), nrow - 2)
    fu = u - float(c0)
    fv = v - float(r0)
    h00 = grid.heights[r0, c0]
    h01 = grid.heights[r0, c0 + 1]
    h10 = grid.heights[r0 + 1, c0]
    h11 = grid.heights[r0 + 1, c0 + 1]
    return wp.lerp(wp.lerp(h00, h01, fu), wp.lerp(h10, h11, fu), fv)


@wp.kernel
def terrain_observation(
    grid: HeightGrid,
    body_q: wp.array[wp.transform],
    bodies_per_world: int,
    points_per_side: int,
    spacing: float,
    obs: wp.array2d[float],
):
    """obs[i, r * n + c] = root height above the terrain at a heading-aligned grid point around the root."""
    i, r, c = wp.tid()
    root = body_q[i * bodies_per_world]
    root_p = wp.transform_get_translation(root)
    half = 0.5 * float(points_per_side - 1)
    local = wp.vec3((float(r) - half) * spacing, (float(c) - half) * spacing, 0.0)
    p = root_p + wp.quat_rotate(heading_quat(wp.transform_get_rotation(root)), local)
    obs[i, r * points_per_side + c] = root_p[2] - terrain_height(grid, p[0], p[1])


@wp.kernel
def offset_reference(
    grid: HeightGrid,
    env_origin: wp.array[wp.vec3],
    mask: wp.array[wp.bool],
    ref_pos: wp.array3d[wp.vec3],
):
    """Move the reference frames of the envs in ``mask`` by their origins and onto the terrain
    under the reference root.

    One thread per (env, frame) so that the root is read before any body moves."""
    i, k = wp.tid()
    if not mask[i]:
        return
    root = ref_pos[i, k, 0] + env_origin[i]
    shift = env_origin[i] + wp.vec3(0.0, 0.0, terrain_height(grid, root[0], root[1]))
    for b in range(ref_pos.shape[2]):
        ref_pos[i, k, b] = ref_pos[i, k, b] + shift
