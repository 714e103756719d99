"""Evaluation figures (PNG): expert usage per dataset, MPJPE_g over time with the active
expert count as a colour band, and the speed survival function of the evaluated motions."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from farm_warp.evaluation.rollout import FAIL_MPJPE, ClipResult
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
    groups = [(g, s["route_share"]) for g, s in summary.items() if "route_share" in s]
    if not groups:
        return None
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(groups), figsize=(3.2 * len(groups), 3.4), squeeze=False)
    for ax, (group, share) in zip(axes[0], groups, strict=True):
        # Percentages inside the wedges (small ones left blank), names in one legend: no overlaps.
        ax.pie(
            share,
            colors=EXPERT_COLOURS[: len(share)],
            startangle=90,
            pctdistance=0.7,
            autopct=lambda pct: f"{pct:.0f}%" if pct >= 4 else "",
            wedgeprops={"linewidth": 1, "edgecolor": "white"},
        )
        ax.set_title(group)
    labels = [f"{k} expert{'s' if k != 1 else ''}" for k in range(len(groups[0][1]))]
    fig.legend(labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    fig.suptitle(title or "Frames by number of active experts")
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return _save(fig, path)


def expert_usage_vs_speed(results: list[ClipResult], path: Path, title: str = "") -> Path | None:
    """Per clip: the mean number of active experts against the reference's mean joint speed as
    played, with the rank correlation in the title (FARM's claim: faster motion, more experts)."""
    points = [(r.mean_joint_speed, mean_route(r)) for r in results if r.route_share is not None]
    if len(points) < 2:
        return None
    speed, usage = np.array(points).T
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.0, 3.6))
    ax.scatter(speed, usage, s=18, color=EXPERT_COLOURS[1])
    ax.set_xlabel("reference mean joint speed as played (m/s)")
    ax.set_ylabel("mean active experts per frame")
    ax.set_title(f"{title or 'Expert usage against motion speed'} (Spearman {spearman(speed, usage):+.2f})", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def mean_route(result: ClipResult) -> float:
    share = np.asarray(result.route_share, dtype=float)
    return float((share * np.arange(share.size)).sum())


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Rank correlation (average ranks for ties); 0 where either side is constant."""

    def ranks(v: np.ndarray) -> np.ndarray:
        order = np.argsort(v, kind="stable")
        r = np.empty(v.size)
        r[order] = np.arange(v.size, dtype=float)
        for value in np.unique(v):  # ties share their mean rank
            tied = v == value
            r[tied] = r[tied].mean()
        return r

    rx, ry = ranks(np.asarray(x, float)), ranks(np.asarray(y, float))
    if rx.std() == 0 or ry.std() == 0:
        return 0.0
    return float(np.corrcoef(rx, ry)[0, 1])


def mpjpe_timeline(result: ClipResult, path: Path, speed: float) -> Path:
    """MPJPE_g per frame; for a mixture-of-experts policy a band underneath shows how many
    experts were active (a base policy has none, so it gets no band)."""
    plt = _pyplot()
    err = 1000 * np.asarray(result.trace["mpjpe_g"])
    share = result.route_share  # None for a base policy
    t = np.arange(1, len(err) + 1) / 30.0
    if share is not None:
        fig, (ax, band) = plt.subplots(2, 1, figsize=(7, 3.6), sharex=True, gridspec_kw={"height_ratios": [5, 1]})
    else:
        fig, ax = plt.subplots(figsize=(7, 3.0))
    ax.plot(t, err, color="black", lw=1.2)
    ax.axhline(1e3 * FAIL_MPJPE, color="#c44e52", ls="--", lw=0.8, label=f"failure threshold ({FAIL_MPJPE:g} m)")
    ax.set_ylabel("MPJPE_g (mm)")
    ax.set_title(f"{result.name} at {speed:g}x ({'success' if result.success else 'failed'})")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    if share is not None:
        from matplotlib.colors import ListedColormap

        experts = np.asarray(result.trace["route"])
        levels = len(share)
        band.imshow(
            experts[None],
            aspect="auto",
            cmap=ListedColormap(EXPERT_COLOURS[:levels]),
            vmin=-0.5,
            vmax=levels - 0.5,
            extent=(t[0], t[-1], 0, 1),
        )
        band.set_yticks([])
        band.set_xlabel("time (s)")
        band.set_ylabel("experts", rotation=0, ha="right", va="center", fontsize=8)
    else:
        ax.set_xlabel("time (s)")
    fig.tight_layout()
    return _save(fig, path)


def learning_curves(runs: dict[str, Path], path: Path, title: str = "") -> Path | None:
    """Evaluation success (and all-clip MPJPE_g) against training minutes and env-steps, one line
    per run, read from the runs' progress.csv files (the rows that carry an evaluation); a run's
    validation clips (``val/*``), where it has them, as a dashed line of the same colour."""
    import csv

    keys = ("time/train_min", "env_steps", "eval/success", "eval/mpjpe_g_all_mm", "val/success", "val/mpjpe_g_all_mm")
    curves = {}
    for label, csv_path in runs.items():
        with open(csv_path, newline="") as f:
            rows = [r for r in csv.DictReader(f) if r.get("eval/success")]
        if rows:
            curves[label] = {k: np.array([float(r.get(k) or "nan") for r in rows]) for k in keys}
    if not curves:
        return None
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharey="row")
    for label, c in curves.items():
        held_out = np.isfinite(c["val/success"])
        for col, x in enumerate((c["time/train_min"], c["env_steps"] / 1e6)):
            line = axes[0, col].plot(x, 100 * c["eval/success"], marker=".", label=label)[0]
            axes[1, col].plot(x, c["eval/mpjpe_g_all_mm"], marker=".", label=label, color=line.get_color())
            if held_out.any():
                style = dict(marker=".", linestyle="--", color=line.get_color(), label=f"{label} (validation)")
                axes[0, col].plot(x[held_out], 100 * c["val/success"][held_out], **style)
                axes[1, col].plot(x[held_out], c["val/mpjpe_g_all_mm"][held_out], **style)
    axes[0, 0].set_ylabel("success (%)\n(MPJPE_g <= 0.5 m throughout)")
    axes[1, 0].set_ylabel("MPJPE_g, all clips (mm)")
    axes[1, 0].set_xlabel("training time (min)")
    axes[1, 1].set_xlabel("env-steps (millions)")
    axes[0, 0].set_ylim(-2, 102)
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    axes[0, 1].legend(loc="lower right", fontsize=8)
    fig.suptitle(title or "Deterministic evaluation of every training clip during training")
    fig.tight_layout()
    return _save(fig, path)
