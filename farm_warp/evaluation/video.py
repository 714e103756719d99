"""Animations of tracked clips, rendered headless (matplotlib's Agg backend: no display, no GPU).

The humanoid is drawn as its skeleton: one thick segment from each body's origin to its
parent's, and a dot per joint. The simulated humanoid is coloured by the number of active
experts (as in the USD export and the MPJPE plots); the reference is a grey ghost. A bar
under the view shows the time in the clip. GIF always works (Pillow, a matplotlib
dependency); ``.mp4`` needs ffmpeg on the PATH.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from farm_warp import skeleton as sk
from farm_warp.evaluation.plots import EXPERT_COLOURS, _pyplot
from farm_warp.evaluation.rollout import ClipResult
from farm_warp.motion.clip import FPS
from farm_warp.utils.io import atomic_path

GHOST = "#9a9a9a"
BONES = [(p, i) for i, p in enumerate(sk.PARENTS) if p >= 0]
VIEW_HALF_WIDTH = 1.2  # m around the root, so that a walk stays in view


def clip_video(result: ClipResult, path: Path, speed: float = 1.0, stride: int = 2) -> Path:
    """An animation of a recorded evaluation clip: simulation over the reference ghost."""
    tr = result.trace
    if not tr or "sim_pos" not in tr:
        raise ValueError(f"clip {result.name} was not recorded; pass its name in record=")
    frames = tr["sim_pos"].shape[0]
    experts = None
    if result.route_share is not None:
        experts = np.concatenate([[0], np.asarray(tr["route"], dtype=int)])[:frames]
    status = "success" if result.success else "failed"
    return render(
        tr["ref_pos"],
        path,
        sim=tr["sim_pos"],
        experts=experts,
        mpjpe=tr.get("mpjpe_g"),
        title=f"{result.name} at {speed:g}x ({status})",
        stride=stride,
        speed=speed,
    )


def render(
    ref: np.ndarray,
    path: Path,
    sim: np.ndarray | None = None,
    experts: np.ndarray | None = None,
    mpjpe: np.ndarray | None = None,
    title: str = "",
    stride: int = 2,
    speed: float = 1.0,
) -> Path:
    """Write an animation of body positions ``ref`` (T, 24, 3), with ``sim`` (T, 24, 3) over it
    when given; every ``stride``-th frame is drawn (frames are 1/30 s of playback)."""
    ref = np.asarray(ref, dtype=np.float64)
    if ref.ndim != 3 or ref.shape[1:] != (sk.NUM_BODIES, 3) or len(ref) < 1:
        raise ValueError(f"body positions must be (frames, {sk.NUM_BODIES}, 3), got {ref.shape}")
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    path = Path(path)
    if path.suffix not in (".gif", ".mp4"):
        raise ValueError(f"{path}: the animation must be a .gif or an .mp4")
    plt = _pyplot()
    from matplotlib import animation

    fig = plt.figure(figsize=(4.8, 4.4), dpi=80)
    ax = fig.add_axes((0.0, 0.1, 1.0, 0.82), projection="3d")
    bar = fig.add_axes((0.08, 0.05, 0.84, 0.03))
    fig.suptitle(title, fontsize=9)
    shown = [sim, ref] if sim is not None else [ref]
    lo = min(float(p[..., 2].min()) for p in shown)
    hi = max(float(p[..., 2].max()) for p in shown)
    top = max(hi, 1.8)
    ax.set_zlim(min(lo, 0.0), top)
    ax.set_box_aspect((1, 1, (top - min(lo, 0.0)) / (2 * VIEW_HALF_WIDTH)), zoom=1.35)
    ax.view_init(elev=12, azim=-60)
    ax.set_xticklabels([])
    ax.set_yticklabels([])
    ax.set_zticklabels([])
    ghost = [ax.plot([], [], [], color=GHOST, lw=5, alpha=0.45, solid_capstyle="round")[0] for _ in BONES]
    body = (
        [ax.plot([], [], [], color=EXPERT_COLOURS[0], lw=3.5, solid_capstyle="round")[0] for _ in BONES]
        if sim is not None
        else []
    )
    ground = ax.plot([], [], [], color="#cccccc", lw=0.6)[0]
    bar.set_xlim(0, 1)
    bar.set_yticks([])
    bar.set_xticks([])
    fill = bar.barh([0], [0.0], color="#4c72b0", height=1.0)[0]
    label = fig.text(0.5, 0.005, "", ha="center", va="bottom", fontsize=8)
    total = len(ref)
    duration = (total - 1) / FPS

    def draw(t: int):
        centre = (sim if sim is not None else ref)[t, 0, :2]
        ax.set_xlim(centre[0] - VIEW_HALF_WIDTH, centre[0] + VIEW_HALF_WIDTH)
        ax.set_ylim(centre[1] - VIEW_HALF_WIDTH, centre[1] + VIEW_HALF_WIDTH)
        ground.set_data_3d([centre[0] - VIEW_HALF_WIDTH, centre[0] + VIEW_HALF_WIDTH], [centre[1]] * 2, [0.0, 0.0])
        for line, (p, c) in zip(ghost, BONES, strict=True):
            line.set_data_3d(ref[t, [p, c], 0], ref[t, [p, c], 1], ref[t, [p, c], 2])
        colour = EXPERT_COLOURS[min(int(experts[t]), len(EXPERT_COLOURS) - 1)] if experts is not None else None
        if sim is not None:
            for line, (p, c) in zip(body, BONES, strict=True):
                line.set_data_3d(sim[t, [p, c], 0], sim[t, [p, c], 1], sim[t, [p, c], 2])
                if colour is not None:
                    line.set_color(colour)
        fill.set_width(t / max(total - 1, 1))
        parts = [f"t = {t / FPS:.2f} / {duration:.2f} s of playback ({speed:g}x)"]
        if experts is not None:
            parts.append(f"{int(experts[t])} expert{'s' if experts[t] != 1 else ''} active")
        if mpjpe is not None and t >= 1:
            parts.append(f"MPJPE_g {1000 * float(mpjpe[t - 1]):.0f} mm")
        label.set_text(" · ".join(parts))
        return [*ghost, *body, ground, fill, label]

    frames = list(range(0, total, stride))
    fps = FPS / stride  # 7.5 for stride 4: matplotlib's stubs say int, its writers take any number
    writer: animation.AbstractMovieWriter
    if path.suffix == ".mp4":
        if not animation.FFMpegWriter.isAvailable():
            raise ValueError(f"{path}: writing .mp4 needs ffmpeg on the PATH; write a .gif instead")
        writer = animation.FFMpegWriter(fps=fps)  # type: ignore[arg-type]  # float fps (see above)
    else:
        writer = animation.PillowWriter(fps=fps)  # type: ignore[arg-type]  # float fps (see above)
    anim = animation.FuncAnimation(fig, draw, frames=frames, blit=False)
    with atomic_path(path, suffix=path.suffix) as tmp:
        anim.save(str(tmp), writer=writer)
    plt.close(fig)
    return path
