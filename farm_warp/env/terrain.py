"""Ground for the tracking env: flat (default) or an irregular height field (bumps and ramps).

FARM trains on rough terrain for robustness and evaluates on flat ground. The height field
is one Newton heightfield shape shared by all worlds, laid over the z = 0 ground plane,
which continues beyond it; the same heights feed the terrain observation.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from farm_warp.env.config import TerrainConfig
from farm_warp.kernels.terrain import HeightGrid


def rough_heights(cfg: TerrainConfig) -> np.ndarray:
    """(n, n) heights >= 0: smooth bumps plus ramps, fading to 0 at the border (no step at the edge)."""
    rng = np.random.default_rng(cfg.seed)
    n = int(round(cfg.size / cfg.resolution)) + 1
    x = np.linspace(-cfg.size / 2, cfg.size / 2, n)
    # Bumps: bilinear upsampling of random control points.
    m = int(np.ceil(cfg.size / cfg.bump_length)) + 1
    ctrl = rng.uniform(0.0, 1.0, (m, m))
    u = (x + cfg.size / 2) / cfg.bump_length
    i0 = np.clip(np.floor(u).astype(int), 0, m - 2)
    f = u - i0
    rows = ctrl[i0] * (1 - f)[:, None] + ctrl[i0 + 1] * f[:, None]
    bumps = rows[:, i0] * (1 - f)[None, :] + rows[:, i0 + 1] * f[None, :]
    heights = cfg.bump_height * bumps
    # Ramps: square frusta of random size, slopes of a few degrees.
    xx, yy = np.meshgrid(x, x)
    for _ in range(cfg.ramp_count):
        cx, cy = rng.uniform(-cfg.size / 2 + 2, cfg.size / 2 - 2, 2)
        top, base = rng.uniform(0.3, 1.0), rng.uniform(1.5, 3.0)
        r = np.maximum(np.abs(xx - cx), np.abs(yy - cy))
        heights += cfg.ramp_height * np.clip((base - r) / (base - top), 0.0, 1.0)
    edge = np.minimum.outer(np.minimum(x - x[0], x[-1] - x), np.minimum(x - x[0], x[-1] - x))
    heights *= np.clip(edge / 1.0, 0.0, 1.0)  # 1 m fade to the plane
    return heights.astype(np.float32)


class Terrain:
    def __init__(self, cfg: TerrainConfig, device: str):
        cfg.validate()
        self.cfg = cfg
        if cfg.kind == "rough":
            self.heights = rough_heights(cfg)
            self.half = cfg.size / 2
        else:
            self.heights = np.zeros((1, 1), np.float32)
            self.half = 0.0
        n = self.heights.shape[0]
        self.grid = HeightGrid()
        self.grid.heights = wp.array2d(self.heights, dtype=float, device=device)  # the struct's type; makes a wp.array
        self.grid.x0 = -self.half
        self.grid.y0 = -self.half
        self.grid.spacing = (2 * self.half / (n - 1)) if n > 1 else 1.0

    @property
    def rough(self) -> bool:
        return self.cfg.kind == "rough"

    def add_to(self, builder) -> None:
        import newton

        builder.add_ground_plane()
        if self.rough:
            n = self.heights.shape[0]
            hfield = newton.Heightfield(
                data=self.heights,
                nrow=n,
                ncol=n,
                hx=self.half,
                hy=self.half,
                min_z=float(self.heights.min()),
                max_z=float(self.heights.max()),
            )
            builder.add_shape_heightfield(heightfield=hfield, label="terrain")

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear heights (numpy), as the kernels compute them."""
        x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
        if not self.rough:
            return np.zeros(np.broadcast(x, y).shape)
        n = self.heights.shape[0]
        s = self.grid.spacing
        u, v = (x + self.half) / s, (y + self.half) / s
        inside = (u >= 0) & (v >= 0) & (u <= n - 1) & (v <= n - 1)
        c0 = np.clip(np.floor(u).astype(int), 0, n - 2)
        r0 = np.clip(np.floor(v).astype(int), 0, n - 2)
        fu, fv = u - c0, v - r0
        h = self.heights
        top = h[r0, c0] * (1 - fu) + h[r0, c0 + 1] * fu
        bottom = h[r0 + 1, c0] * (1 - fu) + h[r0 + 1, c0 + 1] * fu
        return np.where(inside, top * (1 - fv) + bottom * fv, 0.0)
