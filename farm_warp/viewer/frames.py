"""What the viewer shows of one clip played by one checkpoint, frame by frame: the simulated and
reference body poses, MPJPE_g and MPJPE_l per frame, the frame where the clip failed or the
pelvis fell, the actor's route per frame (FARM: its active experts) and the reference's speed.
It is evaluate's own play of the clip (the same env and rules, deterministic actions), so its
numbers are evaluate's (tests/test_view.py)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from farm_warp.env.config import EnvConfig
from farm_warp.evaluation.rollout import (
    FAIL_MPJPE,
    ClipEvaluator,
    ClipResult,
    check_policy,
    clip_frames,
    play_clips,
)
from farm_warp.motion.library import MotionLibrary
from farm_warp.policy.actor_critic import ActorCritic


@dataclass
class ClipFrames:
    """One play of a clip. Poses have one frame more than the per-step series: frame 0 is the
    clip's first frame, before any step; series[k] is measured after step k + 1."""

    label: str
    clip: str
    speed: float
    result: ClipResult
    sim_pos: np.ndarray  # (T + 1, 24, 3) m
    sim_quat: np.ndarray  # (T + 1, 24, 4) x, y, z, w
    ref_pos: np.ndarray
    ref_quat: np.ndarray
    mpjpe_g: np.ndarray  # (T,) m, as the env measures it
    mpjpe_l: np.ndarray  # (T,) m, root-relative, as the env measures it
    route: np.ndarray | None  # (T,) the actor's route (FARM: active experts); None without routes
    ref_speed: np.ndarray  # (T,) m/s, the reference's mean body speed as played
    fail_frame: int | None  # the first pose frame whose MPJPE_g exceeds FAIL_MPJPE (None: success)
    fall_frame: int | None  # the first pose frame with the pelvis down while the reference's is up

    @property
    def frames(self) -> int:
        return len(self.sim_pos)


class ClipPlayer:
    """Plays single clips of ``motions`` with one policy, in an evaluation env built once."""

    def __init__(self, label: str, policy: ActorCritic, env_config: EnvConfig, motions: MotionLibrary, device: str):
        self.label, self.policy, self.motions = label, policy, motions
        self.evaluator = ClipEvaluator(motions, device, env_config, max_envs=1)
        check_policy(self.evaluator.env, policy)
        self.routes = policy.actor.routes > 0

    @torch.no_grad()
    def play(self, clip: str, speed: float) -> ClipFrames:
        if clip not in self.motions.names:
            raise ValueError(f"no clip {clip!r} in the motions")
        if not (speed > 0 and np.isfinite(speed)):
            raise ValueError(f"speed must be positive, got {speed}")
        env, motions = self.evaluator.env, self.motions
        index = motions.names.index(clip)
        starts = np.zeros(motions.num_clips, dtype=np.int64)
        last = clip_frames(motions, env.dt, speed)
        was_training = self.policy.training
        self.policy.eval()
        try:
            (result,) = play_clips(env, self.policy, motions, [index], speed, {clip}, starts, last)
        finally:
            self.policy.train(was_training)
        return frames_of(self.label, result, speed, env.dt, self.routes)


def frames_of(label: str, result: ClipResult, speed: float, dt: float, routes: bool) -> ClipFrames:
    """A recorded ClipResult's trace as the viewer's frames."""
    tr = result.trace
    sim_pos, ref_pos = tr["sim_pos"], tr["ref_pos"]
    mpjpe_g = np.asarray(tr["mpjpe_g"], dtype=np.float64)
    ref_speed = np.linalg.norm(np.diff(ref_pos, axis=0), axis=-1).mean(-1) / dt
    over = np.flatnonzero(mpjpe_g > FAIL_MPJPE)
    down = np.flatnonzero(np.asarray(tr["down"], dtype=bool))  # per step: pose frame k + 1
    return ClipFrames(
        label=label,
        clip=result.name,
        speed=speed,
        result=result,
        sim_pos=sim_pos,
        sim_quat=tr["sim_quat"],
        ref_pos=ref_pos,
        ref_quat=tr["ref_quat"],
        mpjpe_g=mpjpe_g,
        mpjpe_l=np.asarray(tr["mpjpe_l"], dtype=np.float64),
        route=np.asarray(tr["route"]) if routes else None,
        ref_speed=ref_speed,
        fail_frame=int(over[0]) + 1 if len(over) else None,
        fall_frame=int(down[0]) + 1 if len(down) else None,
    )
