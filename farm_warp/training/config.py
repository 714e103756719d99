"""Training configuration and its presets.

Presets set sizes and rates for a machine class; every field can still be changed:
- ``small``: the narrow policy, flat ground, 16 envs, a few minutes on a CPU. Short runs
  need more exploration and faster steps than the paper's: log-std -2.0 (paper -2.9) and
  learning rates 5x the paper's for the actor, 10x for the critic.
- ``paper``: FARM/MaskedMimic sizes, rough training terrain, 4096 envs on one GPU,
  the paper's learning rates (base 2e-5 / 1e-4, FARM 1e-5 / 5e-5).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

from farm_warp.env import EnvConfig, TerrainConfig
from farm_warp.policy.config import POLICY_PRESETS, MoEVariant, PolicyConfig
from farm_warp.ppo.config import PPOConfig

Stage = Literal["base", "farm"]


@dataclass
class TrainConfig:
    stage: Stage = "base"
    preset: str = "small"
    iterations: int = 30
    checkpoint_every: int = 25
    seed: int = 0
    env: EnvConfig = field(default_factory=EnvConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)

    @property
    def uses_moe(self) -> bool:
        return self.stage == "farm" and self.policy.moe.uses_moe

    def validate(self) -> None:
        if self.stage not in ("base", "farm"):
            raise ValueError(f"TrainConfig.stage must be 'base' or 'farm', got {self.stage!r}")
        if self.iterations < 1 or self.checkpoint_every < 1:
            raise ValueError("iterations and checkpoint_every must be >= 1")
        self.env.validate()
        self.policy.validate()
        self.ppo.validate()


PAPER_LR = {"base": (2e-5, 1e-4), "farm": (1e-5, 5e-5)}


def make_config(stage: Stage, preset: str, *, num_envs: int | None = None, iterations: int | None = None,
                seed: int = 0, variant: MoEVariant = "res_moe", bf16: bool = False,
                terrain: str | None = None) -> TrainConfig:  # fmt: skip
    """The preset's configuration for a stage, with the command line's overrides applied."""
    if preset not in POLICY_PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose from {sorted(POLICY_PRESETS)}")
    policy = POLICY_PRESETS[preset]()
    policy.moe = dataclasses.replace(policy.moe, variant=variant)
    actor_lr, critic_lr = PAPER_LR[stage]
    small = preset == "small"
    if small:
        actor_lr, critic_lr = 5 * actor_lr, 10 * critic_lr
        policy.log_std = -2.0
    # paper: 4096 envs x 32 steps in 16 minibatches of 8192 (the MoE's three transformers need
    # the activations of a minibatch in GPU memory).
    ppo = PPOConfig(actor_lr=actor_lr, critic_lr=critic_lr, bf16=bf16,
                    epochs=4 if small else 5, minibatches=4 if small else 16)  # fmt: skip
    # The base policy learns low-dynamic playback (v = 1); FARM accelerates v ~ U[1, 1.5].
    speed = (1.0, 1.0) if stage == "base" else (1.0, 1.5)
    env = EnvConfig(
        num_envs=num_envs or (16 if small else 4096),
        speed_min=speed[0], speed_max=speed[1], seed=seed,
        terrain=TerrainConfig(kind=terrain or ("flat" if small else "rough"), seed=seed),
    )  # fmt: skip
    cfg = TrainConfig(stage=stage, preset=preset, iterations=iterations or (50 if small else 10000),
                      checkpoint_every=25 if small else 250, seed=seed, env=env, policy=policy, ppo=ppo)  # fmt: skip
    cfg.validate()
    return cfg
