"""Evaluation figures (PNG): expert usage per dataset, MPJPE_g over time with the active
expert count as a colour band, and the speed survival function of the evaluated motions."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from farm_warp.evaluation.rollout import ClipResult
from farm_warp.utils.io import atomic_path

EXPERT_COLOURS = ("#4c72b0", "#dd8452", "#c44e52", "#8172b3", "#937860")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=120)
    _pyplot().close(fig)
    return path


def expert_usage_pies(summary: dict[str, dict], path: Path, title: str = "") -> Path | None:
    """One pie per dataset: share of frames run with 0, 1, ..., E experts."""
    groups = [(g, s["expert_share"]) for g, s in summary.items() if "expert_share" in s]
    if not groups:
        return None
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(groups), figsize=(3.2 * len(groups), 3.4), squeeze=False)
    for ax, (group, share) in zip(axes[0], groups, strict=True):
        labels = [f"{k} expert{'s' if k != 1 else ''}" for k in range(len(share))]
        ax.pie(share, labels=labels, colors=EXPERT_COLOURS[: len(share)], autopct="%1.0f%%", startangle=90)
        ax.set_title(group)
    fig.suptitle(title or "Frames by number of active experts")
    fig.tight_layout()
    return _save(fig, path)


def mpjpe_timeline(result: ClipResult, path: Path, speed: float) -> Path:
    """MPJPE_g per frame; the band underneath shows how many experts were active."""
    plt = _pyplot()
    err = 1000 * np.asarray(result.trace["mpjpe_g"])
    experts = np.asarray(result.trace["experts"])
    t = np.arange(1, len(err) + 1) / 30.0
    fig, (ax, band) = plt.subplots(2, 1, figsize=(7, 3.6), sharex=True, gridspec_kw={"height_ratios": [5, 1]})
    ax.plot(t, err, color="black", lw=1.2)
    ax.axhline(500, color="#c44e52", ls="--", lw=0.8, label="failure threshold (0.5 m)")
    ax.set_ylabel("MPJPE_g (mm)")
    ax.set_title(f"{result.name} at {speed:g}x ({'success' if result.success else 'failed'})")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    from matplotlib.colors import ListedColormap

    levels = max(int(experts.max()) + 1, 1)
    band.imshow(experts[None], aspect="auto", cmap=ListedColormap(EXPERT_COLOURS[:levels]), vmin=-0.5,
                vmax=levels - 0.5, extent=(t[0], t[-1], 0, 1))  # fmt: skip
    band.set_yticks([])
    band.set_xlabel("time (s)")
    band.set_ylabel("experts", rotation=0, ha="right", va="center", fontsize=8)
    fig.tight_layout()
    return _save(fig, path)
