"""Physical plausibility of reference clips, checked before training on them.

Two checks, neither with a policy:
- the reference itself: does it sink into the ground, or float above it for longer than any
  flight phase lasts (the whole body clear of the ground for ``max_float_s``)?
- a replay with the residual PD recipe: from the reference state at every ``window_s`` of the
  clip, PD targets on the reference (zero residual actions) for one window. A clip is flagged
  if some window cannot keep the global MPJPE within ``fail_mpjpe`` even for that long: a pose
  the humanoid cannot hold or a motion its joints and contacts cannot produce (a retargeting
  error, a hand through the floor, an unphysical jump).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from farm_warp import skeleton as sk
from farm_warp.env import EnvConfig
from farm_warp.evaluation.rollout import FAIL_MPJPE, evaluation_env_config
from farm_warp.motion.fk import lowest_point
from farm_warp.motion.library import MotionLibrary
from farm_warp.utils.progress import progress_bar


@dataclass
class PlausibilityConfig:
    window_s: float = 1.0  # replay windows: start every window_s, play window_s
    # A window lost sooner than this flags the clip. Balance losses take longer: on the 46 real clips
    # (embedded + ASAP) every window the replay lost, it lost after 0.37-0.97 s (docs/results.md).
    min_hold_s: float = 0.3
    fail_mpjpe: float = FAIL_MPJPE  # m
    max_penetration: float = 0.03  # m below the ground, at any frame
    float_height: float = 0.05  # m: the body's lowest point above this counts as floating...
    max_float_s: float = 1.0  # ...for longer than this (flight phases of jumps last less)
    max_envs: int = 256  # windows replayed in parallel


@dataclass
class ClipCheck:
    name: str
    dataset: str
    problems: list[str] = field(default_factory=list)
    windows: int = 0
    lost: list[tuple[float, float]] = field(default_factory=list)  # windows lost: (start, seconds held), s

    @property
    def plausible(self) -> bool:
        return not self.problems


def reference_problems(library: MotionLibrary, index: int, cfg: PlausibilityConfig) -> list[str]:
    """Ground penetration and floating of the reference clip itself (no physics)."""
    arrays = library.clip_arrays(index)
    pos = torch.as_tensor(arrays["body_pos"], dtype=torch.float64)
    quat = torch.as_tensor(arrays["body_quat"], dtype=torch.float64)
    low = lowest_point(pos, quat).numpy()
    fps = library.clips[index].fps
    out = []
    duration = library.clips[index].duration
    if duration < cfg.min_hold_s:  # no replay window can show it holds; a policy sees a few steps of it
        out.append(f"lasts {duration:.2f} s, less than the {cfg.min_hold_s:g} s a replay must hold")
    if low.min() < -cfg.max_penetration:
        f = int(low.argmin())
        out.append(f"penetrates the ground by {-100 * low.min():.1f} cm (frame {f}, {f / fps:.2f} s)")
    above = low > cfg.float_height
    run, longest, best = 0, 0, 0
    for f, a in enumerate(above):
        run = run + 1 if a else 0
        if run > longest:
            longest, best = run, f - run + 1
    if longest / fps > cfg.max_float_s:
        out.append(
            f"floats: the whole body above {100 * cfg.float_height:.0f} cm for {longest / fps:.1f} s "
            f"from {best / fps:.2f} s"
        )
    return out


def check_clips(
    library: MotionLibrary,
    env_config: EnvConfig,
    device: str = "cpu",
    cfg: PlausibilityConfig | None = None,
    progress: bool = True,
) -> list[ClipCheck]:
    """Both checks for every clip of ``library``; the replay uses ``env_config``'s physics and
    action mapping (a residual-action recipe: zero actions track the reference)."""
    from farm_warp.env import TrackingEnv

    cfg = cfg or PlausibilityConfig()
    checks = [ClipCheck(c.name, c.dataset, reference_problems(library, i, cfg)) for i, c in enumerate(library.clips)]
    windows = [
        (i, float(t))
        for i, c in enumerate(library.clips)
        for t in np.arange(0.0, max(c.duration - 1e-6, 1e-6), cfg.window_s)
    ]
    steps = max(int(round(cfg.window_s * env_config.sim.control_hz)), 1)
    n = min(cfg.max_envs, len(windows))
    env = TrackingEnv(evaluation_env_config(env_config, n, 1.0), library, device)
    dev = env.torch_device
    actions = torch.zeros(n, sk.NUM_DOFS, device=dev)
    bar = progress_bar(total=len(windows), desc="replaying windows", unit="window", disable=not progress)
    for first in range(0, len(windows), n):
        chunk = windows[first : first + n]
        padded = chunk + [chunk[0]] * (n - len(chunk))
        clips = torch.tensor([i for i, _ in padded], device=dev)
        times = torch.tensor([t for _, t in padded], device=dev)
        ends = torch.as_tensor(library.durations[[i for i, _ in padded]], device=dev, dtype=torch.float32)
        env.reset(clips=clips, times=times)
        held = torch.zeros(n, device=dev)  # steps before the replay first lost the reference
        lost = torch.zeros(n, dtype=torch.bool, device=dev)
        for _ in range(steps):
            env.step(actions)
            live = env.info["time"] <= ends + 1e-6
            lost |= live & (env.info["mpjpe_g"] > cfg.fail_mpjpe)
            held += (live & ~lost).float()
        for (i, t), h, f in zip(chunk, held.tolist(), lost.tolist(), strict=False):
            checks[i].windows += 1
            if f:  # lost the reference after h steps
                checks[i].lost.append((t, h / env_config.sim.control_hz))
        bar.update(len(chunk))
    bar.close()
    for c in checks:
        short = [(t, h) for t, h in c.lost if h < cfg.min_hold_s]
        if short:
            where = ", ".join(f"{h:.2f} s from {t:.0f} s" for t, h in short[:4]) + (", ..." if len(short) > 4 else "")
            c.problems.append(
                f"the PD replay loses the reference (MPJPE_g > {cfg.fail_mpjpe:g} m) in under "
                f"{cfg.min_hold_s:g} s in {len(short)} of {c.windows} windows ({where})"
            )
    return checks
