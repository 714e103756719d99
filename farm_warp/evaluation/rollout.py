"""Deterministic evaluation rollouts: every clip once from its first frame, one env per clip.
(Diagnostics may start clips later, from the reference state, or sample training's exploration noise.)

Used by ``python -m farm_warp.evaluate``, by training's evaluation and by mining. A clip
fails, as in the paper, if its global MPJPE exceeds 0.5 m at any frame. Falls (the pelvis
on the ground while the reference pelvis is not) are reported beside it, not counted in it.
Frames are env steps (1/30 s of playback); at speed v each covers v/30 s of the clip.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from farm_warp.env import EnvConfig, TrackingEnv
from farm_warp.evaluation.metrics import acceleration_error, velocity_error
from farm_warp.motion.library import MotionLibrary
from farm_warp.motion.stats import frame_joint_speed
from farm_warp.policy.actor_critic import ActorCritic
from farm_warp.utils.progress import progress_bar

FAIL_MPJPE = 0.5  # m
FALL_PELVIS = 0.3  # m: the pelvis this low while the reference pelvis is above REF_UPRIGHT counts as a fall
REF_UPRIGHT = 0.6


class ObservationMismatch(ValueError):
    pass


@dataclass
class ClipResult:
    name: str
    dataset: str
    frames: int  # env steps played after the clip's first frame (each 1/30 s of playback)
    success: bool  # the paper's rule: global MPJPE never above 0.5 m
    fell: bool  # the pelvis reached the ground while the reference's did not (reported separately)
    max_mpjpe_g: float  # m
    mpjpe_g: float  # mm, mean over bodies and frames
    mpjpe_l: float  # mm
    vel_error: float  # mm/frame
    acc_error: float  # mm/frame^2
    mean_joint_speed: float  # m/s of the reference as played (x speed)
    survived_frames: int  # steps before global MPJPE first exceeded 0.5 m (= frames on success)
    route_share: list[float] | None = None  # fraction of frames on each route (FARM: 0, 1, ..., E active experts)
    trace: dict[str, np.ndarray] = field(default_factory=dict)  # per-frame series of recorded clips
    clip_frames: int = 0  # the clip's stored frames, as data import and inspect count them

    @property
    def survived_share(self) -> float:
        """The share of the clip's frames played before it failed (1 on success)."""
        return self.survived_frames / max(self.frames, 1)


# Contact buffers of the evaluation env (MuJoCo Warp's are fixed). Training terminates a fall
# within steps; evaluation plays a failed clip to its end, crumpled on the ground, with far more
# contacts and constraint rows than training's buffers hold (tests/test_contacts.py). Larger
# buffers change nothing where training's do not overflow.
EVAL_NCONMAX = 256
EVAL_NJMAX = 1024


def evaluation_env_config(base: EnvConfig, num_envs: int, speed: float) -> EnvConfig:
    """The training env with evaluation's episode rules: a fixed speed, flat ground, no
    termination or automatic resets, no start bins. Every other field (physics, observations,
    action mapping, reward) is training's, so a new env field reaches evaluation unchanged."""
    sim = dataclasses.replace(
        base.sim, nconmax=max(base.sim.nconmax, EVAL_NCONMAX), njmax=max(base.sim.njmax, EVAL_NJMAX)
    )
    return dataclasses.replace(
        base,
        num_envs=num_envs,
        sim=sim,
        terrain=dataclasses.replace(base.terrain, kind="flat"),
        start_bins=type(base.start_bins)(),
        fixed_speed=speed,
        termination_distance=None,
        auto_reset=False,
        check_actions=False,
        reset_height_offset=0.0,
        max_episode_steps=10**9,
    )


# Clips played in parallel by default. Clips stream through the envs (an env that finishes its
# clip takes the next, longest first), so every env-step plays a clip until the last few; a CPU
# pays for every env-step, a GPU for a step, so a CPU plays few clips at a time, a GPU many.
GPU_EVAL_ENVS = 1024
CPU_EVAL_ENVS = 16


def eval_envs(num_clips: int, device: str, max_envs: int | None = None) -> int:
    """The envs an evaluation of ``num_clips`` clips builds: ``max_envs``, or the device's default."""
    default = GPU_EVAL_ENVS if str(device).startswith("cuda") else CPU_EVAL_ENVS
    return min(num_clips, max_envs or default)


class ClipEvaluator:
    """Plays every clip of ``motions`` once from its first frame with deterministic actions.

    The env is built once (a few seconds on CPU) and reused by every :meth:`run`, so training
    can evaluate every N iterations. ``max_envs`` clips play at a time (default: up to 1024 on a
    GPU, 16 on a CPU), streamed longest first: an env that finishes its clip takes the next. A
    clip's result does not depend on which env plays it, or beside which clips
    (tests/test_evaluation.py)."""

    def __init__(
        self, motions: MotionLibrary, device: str, env_config: EnvConfig | None = None, max_envs: int | None = None
    ):
        self.motions = motions
        self.num_envs = eval_envs(motions.num_clips, device, max_envs)
        self.env = TrackingEnv(evaluation_env_config(env_config or EnvConfig(), self.num_envs, 1.0), motions, device)

    def run(
        self, policy: ActorCritic | None, speed: float = 1.0, record: set[str] | None = None, progress: bool = False
    ) -> list[ClipResult]:
        """Every clip from its first frame with the policy's mean actions. ``policy=None`` replays the
        reference itself (the simulated state is set onto it each frame, no physics): every clip
        should then succeed with zero error."""
        if not (speed > 0 and np.isfinite(speed)):
            raise ValueError(f"evaluation speed must be positive, got {speed}")
        n_clips = self.motions.num_clips
        starts = np.zeros(n_clips, dtype=np.int64)
        frames = clip_frames(self.motions, self.env.dt, speed)
        check_policy(self.env, policy)
        was_training = policy.training if policy is not None else False
        if policy is not None:
            policy.eval()
        # Longest first: the stream then ends on short clips, the envs idle least. Clip i in env i
        # when every clip has an env of its own.
        order = np.argsort(-frames, kind="stable").tolist() if n_clips > self.num_envs else list(range(n_clips))
        bar = progress_bar(total=n_clips, desc=f"evaluating at {speed:g}x", unit="clip", disable=not progress)
        try:
            played = play_clips(
                self.env, policy, self.motions, order, speed, record or set(), starts, frames, on_done=bar.update
            )
        finally:
            bar.close()
            if policy is not None:
                policy.train(was_training)
        results = dict(zip(order, played, strict=True))
        return [results[c] for c in range(n_clips)]


def clip_frames(motions: MotionLibrary, dt: float, speed: float) -> np.ndarray:
    """Per clip, the env steps after its first frame that play it to its end at ``speed``."""
    return np.floor(np.asarray(motions.durations) / (dt * speed) + 1e-4).astype(np.int64)


def check_policy(env: TrackingEnv, policy: ActorCritic | None) -> None:
    if policy is not None and env.observation_shapes != policy.obs_shapes:
        raise ObservationMismatch(
            f"the policy expects observations {policy.obs_shapes}, the env produces {env.observation_shapes}"
        )


def check_start_frames(motions: MotionLibrary, start_frames, dt: float, speed: float) -> np.ndarray:
    """Start frames (one integer per clip) inside each clip at ``speed``, as an array."""
    starts = np.asarray(start_frames)
    if starts.shape != (motions.num_clips,) or starts.dtype.kind not in "iu":
        raise ValueError(f"start_frames needs one integer frame per clip ({motions.num_clips}), got {start_frames}")
    last = clip_frames(motions, dt, speed)
    if (starts < 0).any() or (starts >= last).any():
        bad = [motions.clips[i].name for i in np.flatnonzero((starts < 0) | (starts >= last))]
        raise ValueError(f"start_frames must lie in [0, the clip's last frame) at {speed:g}x; not so for {bad}")
    return starts


def evaluate_clips(
    policy: ActorCritic | None,
    motions: MotionLibrary,
    device: str,
    speed: float = 1.0,
    max_envs: int | None = None,
    record: set[str] | None = None,
    progress: bool = True,
    env_config: EnvConfig | None = None,
) -> list[ClipResult]:
    """Run ``policy`` deterministically on every clip of ``motions`` at playback ``speed``.

    ``record``: clip names whose per-frame series (MPJPE, active experts, simulated and
    reference body positions) are kept in ``ClipResult.trace`` for plots and USD export."""
    evaluator = ClipEvaluator(motions, device, env_config, max_envs)
    return evaluator.run(policy, speed, record, progress)


class SlotSums:
    """What each env slot accumulates on the device while its clip plays: the error sums behind
    a ClipResult, and the actor's routing counts (``routes`` > 0). A slot restarts when it takes
    the next clip."""

    FIELDS = ("mpjpe_g", "mpjpe_l", "max_g", "vel", "acc", "vel_frames", "acc_frames", "fell", "failing", "survived")

    def __init__(self, n: int, routes: int, sim: torch.Tensor, ref: torch.Tensor):
        """``sim``, ``ref``: the body positions (n, 24, 3) at the slots' first frames."""
        dev = sim.device
        zeros = lambda: torch.zeros(n, device=dev)  # noqa: E731
        self.mpjpe_g, self.mpjpe_l, self.max_g = zeros(), zeros(), zeros()  # m
        self.vel, self.acc, self.vel_frames, self.acc_frames = zeros(), zeros(), zeros(), zeros()
        self.fell = torch.zeros(n, dtype=torch.bool, device=dev)
        self.down = torch.zeros(n, dtype=torch.bool, device=dev)  # the last frame's fall condition
        self.failing = torch.zeros(n, dtype=torch.bool, device=dev)
        self.survived = torch.zeros(n, dtype=torch.long, device=dev)
        self.routes = torch.zeros(n, max(routes, 1), device=dev)
        # The last two frames of each slot's clip, for the velocity and acceleration errors, and how
        # many frames it has played (an acceleration needs two before the current one).
        self._sim = [sim.clone(), sim.clone()]
        self._ref = [ref.clone(), ref.clone()]
        self._played = torch.zeros(n, device=dev)

    def restart(self, slots: torch.Tensor, sim: torch.Tensor, ref: torch.Tensor) -> None:
        """The slots ``slots`` start a new clip, at the frame ``sim`` / ``ref`` hold for them."""
        for name in self.FIELDS:
            getattr(self, name)[slots] = 0
        self.routes[slots] = 0
        self._played[slots] = 0
        for history, now in ((self._sim, sim), (self._ref, ref)):
            history[0][slots] = now[slots]
            history[1][slots] = now[slots]

    def add(self, live: torch.Tensor, info: dict, sim: torch.Tensor, ref: torch.Tensor, route=None) -> None:
        """One frame: ``live`` (n,) float, 1 for the slots whose clip still plays; ``info``: the
        env's step metrics (MPJPE as the env measures it); ``sim`` / ``ref``: body positions."""
        g, l = info["mpjpe_g"], info["mpjpe_l"]
        self.mpjpe_g += g * live
        self.mpjpe_l += l * live
        self.max_g = torch.maximum(self.max_g, g * live)
        self.failing |= g > FAIL_MPJPE
        self.survived += ((live > 0) & ~self.failing).long()
        self.down = (live > 0) & (sim[:, 0, 2] < FALL_PELVIS) & (ref[:, 0, 2] > REF_UPRIGHT)  # this frame
        self.fell |= self.down
        previous, before = self._sim[1], self._sim[0]
        previous_ref, before_ref = self._ref[1], self._ref[0]
        self.vel += velocity_error(torch.stack([previous, sim]), torch.stack([previous_ref, ref]))[0] * live
        self.vel_frames += live
        accelerating = live * (self._played >= 1)
        window = (torch.stack([before, previous, sim]), torch.stack([before_ref, previous_ref, ref]))
        self.acc += acceleration_error(*window)[0] * accelerating
        self.acc_frames += accelerating
        self._sim, self._ref = [previous, sim], [previous_ref, ref]
        self._played += live
        if route is not None:
            self.routes.scatter_add_(1, route[:, None], live[:, None])

    def row(self, slot: int) -> dict[str, torch.Tensor]:
        """The sums of one slot (device tensors: read when every clip has played)."""
        return {name: getattr(self, name)[slot].clone() for name in (*self.FIELDS, "routes")}


class ClipTrace:
    """The per-frame series of one recorded clip (in env slot ``i``): MPJPE_g and MPJPE_l, the
    actor's route, whether the frame counts as fallen (``SlotSums.down``: evaluation's own rule),
    and the simulated and reference body poses (these from the clip's first frame, one more)."""

    def __init__(self, env: TrackingEnv, i: int):
        self.i = i
        names = ("mpjpe_g", "mpjpe_l", "route", "down", "sim_pos", "ref_pos", "sim_quat", "ref_quat")
        self.series: dict[str, list] = {k: [] for k in names}
        self._poses(env)

    def _poses(self, env: TrackingEnv) -> None:
        i, now = self.i, env.now.torch
        self.series["sim_pos"].append(env.art.body_pos[i].cpu().clone())
        self.series["ref_pos"].append(now["pos"][i, 0].cpu().clone())
        self.series["sim_quat"].append(env.art.body_quat[i].cpu().clone())
        self.series["ref_quat"].append(now["quat"][i, 0].cpu().clone())

    def add(self, env: TrackingEnv, route: torch.Tensor | None, down: torch.Tensor) -> None:
        self.series["mpjpe_g"].append(float(env.info["mpjpe_g"][self.i]))
        self.series["down"].append(bool(down[self.i]))
        self.series["mpjpe_l"].append(float(env.info["mpjpe_l"][self.i]))
        self.series["route"].append(int(route[self.i]) if route is not None else 0)
        self._poses(env)

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            k: (np.stack([x.numpy() for x in v]) if k.endswith(("pos", "quat")) else np.asarray(v))
            for k, v in self.series.items()
        }


@torch.no_grad()
def play_clips(
    env: TrackingEnv,
    policy: ActorCritic | None,
    motions: MotionLibrary,
    clips: list[int],
    speed: float,
    record: set[str],
    start_frames: np.ndarray,
    last_frames: np.ndarray,
    generator: torch.Generator | None = None,
    on_done: Callable[[int], None] | None = None,
) -> list[ClipResult]:
    """The clips ``clips`` (indices into ``motions``, any number) played in ``env``'s slots as a
    stream: each slot plays a clip from its ``start_frames`` entry (from the reference state there)
    to its ``last_frames`` entry (both per clip of ``motions``), then takes the next clip of the
    list, so every env-step plays a clip while clips remain. Results in the order of ``clips``; a
    result's ``frames`` counts the frames played. ``on_done(k)``: k clips finished (progress).
    With a ``generator`` the actions sample the policy's exploration noise instead of taking its
    mean (diagnostics; the evaluation is deterministic)."""
    n, dev = env.num_envs, env.torch_device
    frames_left = (last_frames - start_frames)[clips]
    routes = policy.actor.routes if policy is not None else 0
    # Slot s plays clips[order[s]] first; the queue holds the rest, in order.
    first = list(range(min(n, len(clips))))
    queue = list(range(len(first), len(clips)))
    slot_item = first + [first[0]] * (n - len(first))  # idle slots replay a clip, unread
    playing = np.array([s < len(first) for s in range(n)])

    def start(slots: list[int], items: list[int]) -> None:
        picked = [clips[i] for i in items]
        times = torch.as_tensor(start_frames[picked], device=dev).float() * (env.dt * speed)
        env.reset(
            clips=torch.tensor(picked, device=dev),
            times=times,
            speeds=torch.full((len(slots),), speed, device=dev),
            envs=torch.tensor(slots, device=dev) if len(slots) < n else None,
        )

    start(list(range(n)), slot_item)
    sums = SlotSums(n, routes, env.art.body_pos.clone(), env.now.torch["pos"][:, 0].clone())
    traces = {s: ClipTrace(env, s) for s in range(len(first)) if motions.clips[clips[s]].name in record}
    played = np.zeros(n, dtype=np.int64)
    done: dict[int, tuple[dict, dict]] = {}  # item -> (sums row, trace arrays)
    obs = env.obs
    live = torch.as_tensor(playing, dtype=torch.float32, device=dev)  # rebuilt only when a slot changes
    while len(done) < len(clips):
        route = None
        if policy is None:
            obs, _, _, _, info = env.step_reference()
        else:
            actions, _, _, aux = policy.act(obs, deterministic=generator is None, generator=generator)
            obs, _, _, _, info = env.step(actions)
            route = policy.actor.route(aux) if routes else None
        played += playing
        sums.add(live, info, env.art.body_pos.clone(), env.now.torch["pos"][:, 0].clone(), route)
        for trace in traces.values():
            trace.add(env, route, sums.down)
        finished = [s for s in range(n) if playing[s] and played[s] >= frames_left[slot_item[s]]]
        for s in finished:
            recorded = traces.pop(s).arrays() if s in traces else {}
            done[slot_item[s]] = (sums.row(s), recorded)
            playing[s] = False
        if on_done is not None and finished:
            on_done(len(finished))
        nxt = [(s, queue.pop(0)) for s in finished if queue]
        if nxt:
            slots, items = [s for s, _ in nxt], [i for _, i in nxt]
            start(slots, items)
            index = torch.tensor(slots, device=dev)
            sums.restart(index, env.art.body_pos.clone(), env.now.torch["pos"][:, 0].clone())
            for s, i in nxt:
                slot_item[s], playing[s], played[s] = i, True, 0
                if motions.clips[clips[i]].name in record:
                    traces[s] = ClipTrace(env, s)
        if finished:
            live = torch.as_tensor(playing, dtype=torch.float32, device=dev)
    return [clip_result(motions, clips[i], speed, int(frames_left[i]), *done[i], routes) for i in range(len(clips))]


def clip_result(
    motions: MotionLibrary, c: int, speed: float, steps: int, sums: dict, trace: dict, routes: int
) -> ClipResult:
    """A slot's sums (``SlotSums.row``) after clip ``c`` played ``steps`` frames, as its result."""
    info = motions.clips[c]
    f = float(max(steps, 1))
    max_g = float(sums["max_g"])
    return ClipResult(
        name=info.name,
        dataset=info.dataset,
        frames=steps,
        success=bool(max_g <= FAIL_MPJPE),
        fell=bool(sums["fell"]),
        max_mpjpe_g=max_g,
        mpjpe_g=1000 * float(sums["mpjpe_g"]) / f,
        mpjpe_l=1000 * float(sums["mpjpe_l"]) / f,
        vel_error=1000 * float(sums["vel"]) / max(float(sums["vel_frames"]), 1.0),
        acc_error=1000 * float(sums["acc"]) / max(float(sums["acc_frames"]), 1.0),
        mean_joint_speed=float(frame_joint_speed(motions, c).mean()) * speed,
        survived_frames=int(sums["survived"]),
        route_share=(sums["routes"] / f).tolist() if routes else None,
        trace=trace,
        clip_frames=info.num_frames,
    )
