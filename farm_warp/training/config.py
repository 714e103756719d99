"""Training configuration and its presets.

Presets set the recipe; every field can still be changed (``--set section.field=value``):
- ``paper``: FARM's and ProtoMotions' values exactly (FC transformer, absolute PD targets,
  log-std -2.9, one mini-epoch, lr 2e-5 / 1e-4, rough terrain): trains for days.
- ``fast``: the recipe measured to track our clips within minutes on one GPU: residual PD
  targets around the reference, a narrower transformer, more exploration, faster rates.
- ``small``: ``fast`` at CPU scale (16 envs, the narrow policy): the CPU demo and the tests.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

from farm_warp.env import EnvConfig, TerrainConfig
from farm_warp.policy.config import MoEVariant, PolicyConfig, fast_policy, paper_policy, small_policy
from farm_warp.ppo.config import PPOConfig

Stage = Literal["base", "farm"]


@dataclass
class EvalConfig:
    """The deterministic pass over every training clip that judges training (training/monitor.py)."""

    every: int = 25  # iterations between passes (0: never); one also runs before the first iteration
    target_success: float | None = None  # stop once the pass's success rate (0..1] reaches this
    reweight_clips: bool = True  # draw episodes from failing clips more often
    min_weight: float = 0.1  # a solved clip's weight, against 1.1 for one that fails at its first frame
    speed: float | None = None  # playback speed; None: the middle of training's range (base 1.0, FARM 1.25)

    def validate(self) -> None:
        if self.every < 0:
            raise ValueError(f"EvalConfig.every must be >= 0, got {self.every}")
        if self.target_success is not None and not 0 < self.target_success <= 1:
            raise ValueError(f"the target success rate must lie in (0, 1], got {self.target_success}")
        if self.target_success is not None and self.every == 0:
            raise ValueError("a target success rate (--target-success) needs the evaluation (--eval-every > 0)")
        if self.min_weight <= 0:
            raise ValueError(f"EvalConfig.min_weight must be positive, got {self.min_weight}")
        if self.speed is not None and not self.speed > 0:
            raise ValueError(f"EvalConfig.speed must be positive, got {self.speed}")


@dataclass
class TrainConfig:
    stage: Stage = "base"
    preset: str = "small"  # where the values came from (make_config); informational
    iterations: int = 30
    checkpoint_every: int = 25
    time_limit_min: float | None = None  # stop once this many minutes are trained (across resumes)
    keep_checkpoints: bool = False  # also keep iter_<n>.pt every checkpoint_every (default: latest and best)
    # Per-iteration decay of an average of the policy's weights (training/weight_average.py) that is
    # evaluated and saved as the run's policy; 0: the raw weights. 0.9 averages about 10 iterations.
    weight_average_decay: float = 0.0
    seed: int = 0
    env: EnvConfig = field(default_factory=EnvConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    evaluation: EvalConfig = field(default_factory=EvalConfig)

    @property
    def evaluation_speed(self) -> float:
        """FARM trains on v ~ U[1, 1.5] and is judged at the mining speed 1.25; the base at 1.0."""
        if self.evaluation.speed is not None:
            return self.evaluation.speed
        return 0.5 * (self.env.speed_min + self.env.speed_max)

    @property
    def uses_moe(self) -> bool:
        return self.stage == "farm" and self.policy.moe.uses_moe

    @property
    def freezes_base(self) -> bool:
        """The MoE variants whose base tracker stays fixed while the experts learn."""
        return self.uses_moe and self.policy.moe.freezes_base

    @property
    def router_loss_weight(self) -> float:
        """PPO's lambda_speed: the SAR router's cross-entropy weight, 0 where there is no SAR."""
        moe = self.policy.moe
        return moe.lambda_speed if (self.uses_moe and moe.uses_sar) else 0.0

    def validate(self) -> None:
        if self.stage not in ("base", "farm"):
            raise ValueError(f"TrainConfig.stage must be 'base' or 'farm', got {self.stage!r}")
        if self.iterations < 1 or self.checkpoint_every < 1:
            raise ValueError("iterations and checkpoint_every must be >= 1")
        if not 0.0 <= self.weight_average_decay < 1.0:
            raise ValueError(f"TrainConfig.weight_average_decay must lie in [0, 1), got {self.weight_average_decay}")
        if self.time_limit_min is not None and not self.time_limit_min > 0:
            raise ValueError(f"the time limit must be positive minutes, got {self.time_limit_min}")
        self.env.validate()
        self.policy.validate()
        self.ppo.validate()
        self.evaluation.validate()
        if self.ppo.compile and self.uses_moe and self.policy.moe.execution == "gather":
            raise ValueError("ppo.compile needs policy.moe.execution=dense: gathered experts run on new row counts "
                             "every minibatch, which torch.compile would recompile for")  # fmt: skip


PAPER_LR = {"base": (2e-5, 1e-4), "farm": (1e-5, 5e-5)}
PRESETS = ("paper", "fast", "small")
PAPER_MINIBATCH = {"base": 16384, "farm": 2048}  # samples per gradient step (ProtoMotions; FARM's table)


def make_config(stage: Stage, preset: str, *, num_envs: int | None = None, iterations: int | None = None,
                seed: int = 0, variant: MoEVariant = "res_moe", bf16: bool = False,
                terrain: str | None = None) -> TrainConfig:  # fmt: skip
    """The preset's configuration for a stage, with the command line's overrides applied."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose from {', '.join(PRESETS)}")
    build = {"paper": _paper, "fast": _fast, "small": _small}[preset]
    cfg = build(stage, num_envs)
    cfg.preset = preset
    cfg.policy.moe = dataclasses.replace(cfg.policy.moe, variant=variant)
    cfg.ppo.bf16 = bf16
    # The base policy learns low-dynamic playback (v = 1); FARM accelerates v ~ U[1, 1.5].
    cfg.env.speed_min, cfg.env.speed_max = (1.0, 1.0) if stage == "base" else (1.0, 1.5)
    kind = terrain or cfg.env.terrain.kind
    cfg.env.terrain = TerrainConfig(kind=kind)
    set_seed(cfg, seed)
    if preset == "paper":  # ProtoMotions: 0.25 m on flat ground, 0.5 m on terrain
        cfg.env.termination_distance = 0.5 if kind == "rough" else 0.25
    if iterations is not None:
        cfg.iterations = iterations
    cfg.validate()
    return cfg


def set_seed(cfg: TrainConfig, seed: int) -> None:
    """One seed for the initial networks, the action noise, the episodes and the terrain."""
    cfg.seed = cfg.env.seed = seed
    cfg.env.terrain = dataclasses.replace(cfg.env.terrain, seed=seed)


def set_num_envs(cfg: TrainConfig, num_envs: int) -> None:
    """Another env count for a config (a run started from a checkpoint's): the minibatches keep
    their size, so the recipe's gradient steps stay what they were."""
    size = cfg.env.num_envs * cfg.ppo.horizon // cfg.ppo.minibatches
    cfg.env.num_envs = num_envs
    cfg.ppo.minibatches = _minibatches(num_envs, cfg.ppo.horizon, size)


def _minibatches(num_envs: int, horizon: int, minibatch_size: int) -> int:
    return max(num_envs * horizon // minibatch_size, 1)


def _paper(stage: Stage, num_envs: int | None) -> TrainConfig:
    """FARM's and ProtoMotions' values: the FC transformer, absolute PD targets, fixed log-std
    -2.9, one mini-epoch of 16384-sample minibatches over 4096 envs x 32 steps (FARM stage: 512
    envs, minibatch 2048), gradient clip 50, rough terrain."""
    envs = num_envs or (4096 if stage == "base" else 512)
    actor_lr, critic_lr = PAPER_LR[stage]
    ppo = PPOConfig(horizon=32, epochs=1, minibatches=_minibatches(envs, 32, PAPER_MINIBATCH[stage]),
                    actor_lr=actor_lr, critic_lr=critic_lr, max_grad_norm=50.0, bounds_loss_coef=10.0)  # fmt: skip
    env = EnvConfig(num_envs=envs, terrain=TerrainConfig(kind="rough"))
    return TrainConfig(stage=stage, iterations=100000, checkpoint_every=250, env=env, policy=paper_policy(), ppo=ppo,
                       evaluation=EvalConfig(every=100))  # fmt: skip


def _fast(stage: Stage, num_envs: int | None) -> TrainConfig:
    """The recipe that trains a tracker in minutes on one GPU (README, "Training that tracks").

    Residual PD targets around the reference with velocity feed-forward (the untrained policy
    replays the clip, the policy learns corrections), a narrower transformer, more exploration
    (log-std -2.0 on a 1 rad action scale: 0.135 rad, against the paper's 0.17 rad on pi) and
    faster rates than the paper's; flat ground."""
    envs = num_envs or 4096
    policy = fast_policy()
    policy.log_std, policy.head_init_scale = -2.0, 0.01
    actor_lr, critic_lr = (1e-4, 1e-3) if stage == "base" else (5e-5, 5e-4)
    ppo = PPOConfig(horizon=32, epochs=2, minibatches=_minibatches(envs, 32, 32768), actor_lr=actor_lr,
                    critic_lr=critic_lr)  # fmt: skip
    env = EnvConfig(num_envs=envs, residual_actions=True, terrain=TerrainConfig(kind="flat"))
    env.sim.action_scale = 1.0
    return TrainConfig(stage=stage, iterations=2000, checkpoint_every=50, env=env, policy=policy, ppo=ppo,
                       evaluation=EvalConfig(every=10))  # fmt: skip


def _small(stage: Stage, num_envs: int | None) -> TrainConfig:
    """The fast recipe at CPU scale: the narrow policy, 16 envs, a few minutes on two cores."""
    envs = num_envs or 16
    cfg = _fast(stage, envs)
    cfg.policy = dataclasses.replace(small_policy(), log_std=cfg.policy.log_std,
                                     head_init_scale=cfg.policy.head_init_scale)  # fmt: skip
    cfg.ppo = dataclasses.replace(cfg.ppo, epochs=4, minibatches=4)
    cfg.iterations, cfg.checkpoint_every = 50, 25
    cfg.evaluation = EvalConfig(every=25)
    return cfg
