"""The training configuration (typed dataclasses). The recipes that fill it in are in presets.py."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

from farm_warp.env import EnvConfig
from farm_warp.policy.config import MoEVariant, PolicyConfig
from farm_warp.ppo.config import PPOConfig

Stage = Literal["base", "farm"]
MINING_SPEED = 1.25  # FARM mines the clips its base fails when played this much faster
# A base that tracks fewer of its clips than this would mine nearly all of them: FARM then
# learns what the base never did. A run below it is told to train on, not to mine.
MINE_FROM_SUCCESS = 0.5


BUILT_IN_KINDS = ("tracker", "residual_moe")


def stage_policy_kind(stage: Stage, variant: MoEVariant = "res_moe") -> str:
    """The built-in policy a stage trains: the base tracker, or for FARM the residual MoE on it
    (the fa_only ablation fine-tunes the base tracker itself)."""
    return "residual_moe" if stage == "farm" and variant != "fa_only" else "tracker"


@dataclass
class EvalConfig:
    """The deterministic pass over every training clip that judges training (training/monitor.py)."""

    every: int = 25  # iterations between passes (0: never); one also runs before the first iteration
    target_success: float | None = None  # stop once the pass's success rate (0..1] reaches this
    reweight_clips: bool = True  # draw episodes from failing clips more often
    min_weight: float = 0.1  # a solved clip's weight, against 1.1 for one that fails at its first frame
    speed: float | None = None  # playback speed; None: the middle of training's range (base 1.0, FARM 1.25)
    # Large corpora: most passes play a fixed sample of this many training clips (0: every clip in
    # every pass), every full_every-th pass (and the last) all of them and the validation clips.
    sample_clips: int = 0
    full_every: int = 5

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
        if self.sample_clips < 0 or self.full_every < 1:
            raise ValueError(
                f"EvalConfig.sample_clips must be >= 0 and full_every >= 1, got {self.sample_clips}, {self.full_every}"
            )


@dataclass
class TrainConfig:
    stage: Stage = "base"
    preset: str = "small"  # which recipe of presets.py filled this config in; informational
    iterations: int = 30
    checkpoint_every: int = 25  # latest.pt every this many iterations (and when the run stops)
    # ... and once this many minutes have passed since the last save, so that a kill loses at most
    # about that much (a CPU's iterations take seconds); None: by iteration count only.
    checkpoint_every_min: float | None = 1.0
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
    def fine_tunes_a_base(self) -> bool:
        """The FARM stage: it starts from a base policy and keeps the base's observation statistics."""
        return self.stage == "farm"

    @property
    def evaluation_speed(self) -> float:
        """FARM trains on v ~ U[1, 1.5] and is judged at the mining speed 1.25; the base at 1.0."""
        if self.evaluation.speed is not None:
            return self.evaluation.speed
        return 0.5 * (self.env.speed_min + self.env.speed_max)

    def validate(self) -> None:
        if self.stage not in ("base", "farm"):
            raise ValueError(f"TrainConfig.stage must be 'base' or 'farm', got {self.stage!r}")
        if self.iterations < 1 or self.checkpoint_every < 1:
            raise ValueError("iterations and checkpoint_every must be >= 1")
        if self.checkpoint_every_min is not None and not self.checkpoint_every_min > 0:
            raise ValueError(
                f"TrainConfig.checkpoint_every_min must be positive (or none), got {self.checkpoint_every_min}"
            )
        if not 0.0 <= self.weight_average_decay < 1.0:
            raise ValueError(f"TrainConfig.weight_average_decay must lie in [0, 1), got {self.weight_average_decay}")
        if self.time_limit_min is not None and not self.time_limit_min > 0:
            raise ValueError(f"the time limit must be positive minutes, got {self.time_limit_min}")
        self.env.validate()
        self.policy.validate()
        self.ppo.validate()
        self.evaluation.validate()
        expected = stage_policy_kind(self.stage, self.policy.moe.variant)
        if self.policy.kind in BUILT_IN_KINDS and self.policy.kind != expected:
            raise ValueError(
                f"the {self.stage} stage with variant {self.policy.moe.variant} trains policy.kind {expected}, "
                f"not {self.policy.kind} (choose the variant with --variant)"
            )
        if self.ppo.compile or self.ppo.compile_rollout:
            from farm_warp.policy.kinds import actor_class  # torch: only where compiling is asked for

            self.ppo.check_static_shapes(actor_class(self.policy.kind), self.policy)


def set_seed(cfg: TrainConfig, seed: int) -> None:
    """One seed for the initial networks, the action noise, the episodes and the terrain."""
    cfg.seed = cfg.env.seed = seed
    cfg.env.terrain = dataclasses.replace(cfg.env.terrain, seed=seed)


def set_num_envs(cfg: TrainConfig, num_envs: int) -> None:
    """Another env count for a config (a run started from a checkpoint's): the minibatches keep
    their size, so the recipe's gradient steps stay what they were."""
    size = cfg.env.num_envs * cfg.ppo.horizon // cfg.ppo.minibatches
    cfg.env.num_envs = num_envs
    cfg.ppo.minibatches = max(num_envs * cfg.ppo.horizon // size, 1)
