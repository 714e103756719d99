"""The training recipes, each one function that returns a complete :class:`TrainConfig`
(``wide`` and ``small`` as ``fast`` with what they change).

- ``paper``: FARM's and ProtoMotions' values (FC transformer, absolute PD targets, log-std -2.9,
  one mini-epoch, lr 2e-5 / 1e-4, FARM stage 1e-5 / 5e-5, rough terrain): trains for days.
- ``fast``: the recipe measured to track our clips within minutes on one GPU: residual PD
  targets around the reference, a narrow transformer, more exploration, faster rates, flat
  ground (docs/recipe.md says why).
- ``wide``: ``fast``'s recipe with a policy wide enough for hundreds of clips (256-d tokens,
  4 layers, 1024-wide action head and critic), failure-weighted start bins, a compiled update and
  rollout forward.
- ``small``: ``fast`` at CPU scale (16 envs, a narrow policy): the CPU demo and the tests.

Every preset takes the stage: FARM's rule that the base learns clips at their own speed
(v = 1) and the FARM stage at v ~ U[1, 1.5] with lower rates is part of each recipe. Any field
can still be changed afterwards (``--set section.field=value``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from farm_warp.articulation.config import SimConfig
from farm_warp.env.config import FARM_SPEEDS, EnvConfig, StartBinsConfig, TerrainConfig, TerrainKind
from farm_warp.policy.config import MoEConfig, MoEVariant, PolicyConfig
from farm_warp.ppo.config import PPOConfig
from farm_warp.training.config import EvalConfig, Stage, TrainConfig, set_seed, stage_policy_kind


def stage_speeds(stage: Stage) -> tuple[float, float]:
    """Playback speeds of training episodes: the clip's own (base), FARM's U[1, 1.5] (farm)."""
    return (1.0, 1.0) if stage == "base" else FARM_SPEEDS


def minibatches(num_envs: int, horizon: int, minibatch_size: int) -> int:
    """Gradient steps per epoch that give minibatches of about ``minibatch_size`` samples."""
    return max(num_envs * horizon // minibatch_size, 1)


def paper(stage: Stage, num_envs: int | None = None, terrain: TerrainKind = "rough") -> TrainConfig:
    """FARM's and ProtoMotions' values: the FC transformer, absolute PD targets, fixed log-std -2.9,
    one mini-epoch of 16384-sample minibatches over 4096 envs x 32 steps (FARM stage: 512 envs,
    minibatches of 2048, lr 1e-5 / 5e-5; the update compiled), gradient clip 50, rough terrain (termination at 0.5 m;
    0.25 m on flat ground, as ProtoMotions)."""
    envs = num_envs or (4096 if stage == "base" else 512)
    actor_lr, critic_lr = (2e-5, 1e-4) if stage == "base" else (1e-5, 5e-5)
    size = 16384 if stage == "base" else 2048
    speed_min, speed_max = stage_speeds(stage)
    return TrainConfig(
        stage=stage,
        preset="paper",
        iterations=100000,
        checkpoint_every=250,
        env=EnvConfig(
            num_envs=envs,
            terrain=TerrainConfig(kind=terrain),
            speed_min=speed_min,
            speed_max=speed_max,
            termination_distance=0.5 if terrain == "rough" else 0.25,
        ),
        policy=PolicyConfig(
            kind=stage_policy_kind(stage),
            token_dim=512,
            encoder_hidden=(256, 256),
            terrain_hidden=(256, 256),
            layers=4,
            heads=4,
            feedforward=1024,
            output_hidden=(1024, 1024, 1024),
            critic_hidden=(1024, 1024, 1024, 1024),
            log_std=-2.9,
            head_init_scale=1.0,
            moe=MoEConfig(router_hidden=256),
        ),
        ppo=PPOConfig(
            horizon=32,
            epochs=1,
            minibatches=minibatches(envs, 32, size),
            actor_lr=actor_lr,
            critic_lr=critic_lr,
            max_grad_norm=50.0,
            bounds_loss_coef=10.0,
            compile=True,  # the base's update 1.45x faster in bf16 (docs/benchmarks.md)
        ),
        evaluation=EvalConfig(every=100),
    )


def fast(stage: Stage, num_envs: int | None = None, terrain: TerrainKind = "flat") -> TrainConfig:
    """Residual PD targets around the reference with velocity feed-forward on a 1 rad action
    scale (the untrained policy replays the clip; the policy learns corrections), termination
    0.25 m from the reference, a 128-d two-layer transformer, log-std -2.0 (0.135 rad, against
    the paper's 0.17 rad on pi), two epochs of 32768-sample minibatches, lr 1e-4 / 1e-3 (FARM
    stage 5e-5 / 5e-4), flat ground. ``wide`` and ``small`` are this recipe with overrides."""
    envs = num_envs or 4096
    actor_lr, critic_lr = (1e-4, 1e-3) if stage == "base" else (5e-5, 5e-4)
    speed_min, speed_max = stage_speeds(stage)
    return TrainConfig(
        stage=stage,
        preset="fast",
        iterations=2000,
        checkpoint_every=50,
        env=EnvConfig(
            num_envs=envs,
            sim=SimConfig(action_scale=1.0),
            residual_actions=True,
            terrain=TerrainConfig(kind=terrain),
            speed_min=speed_min,
            speed_max=speed_max,
            termination_distance=0.25,
        ),
        policy=PolicyConfig(
            kind=stage_policy_kind(stage),
            token_dim=128,
            encoder_hidden=(256,),
            terrain_hidden=(128,),
            layers=2,
            heads=4,
            feedforward=256,
            output_hidden=(512, 512),
            critic_hidden=(256, 256, 256),  # its first layer sees all 7k inputs: it dominates the size
            log_std=-2.0,
            head_init_scale=0.01,
            moe=MoEConfig(router_hidden=128),
        ),
        ppo=PPOConfig(
            horizon=32,
            epochs=2,
            minibatches=minibatches(envs, 32, 32768),
            actor_lr=actor_lr,
            critic_lr=critic_lr,
        ),
        evaluation=EvalConfig(every=10),
    )


def wide(stage: Stage, num_envs: int | None = None, terrain: TerrainKind = "flat") -> TrainConfig:
    """``fast`` with a policy for hundreds of clips (a 256-d, 4-layer transformer, a 1024-wide
    action head and critic), episodes that start where their clip fails (start bins of 1 s, a
    10% uniform floor) and twice the iterations."""
    cfg = fast(stage, num_envs, terrain)
    cfg.preset, cfg.iterations = "wide", 4000
    cfg.env.start_bins = StartBinsConfig(enabled=True, seconds=1.0, uniform_floor=0.1)
    cfg.policy = dataclasses.replace(
        cfg.policy,
        token_dim=256,
        encoder_hidden=(512,),
        layers=4,
        feedforward=512,
        output_hidden=(1024, 1024),
        critic_hidden=(1024, 1024, 1024),
        moe=dataclasses.replace(cfg.policy.moe, router_hidden=256),
    )
    cfg.ppo.compile = True  # training 1.24x faster (base), 1.28x (FARM) on one GPU (docs/benchmarks.md)
    cfg.ppo.compile_rollout = True  # and the rollout's forward: a further 1.06x (base), 1.03x (FARM)
    return cfg


SMALL_ENVS = 16  # the CPU preset's envs: a few minutes on two cores


def small(stage: Stage, num_envs: int | None = None, terrain: TerrainKind = "flat") -> TrainConfig:
    """``fast`` at CPU scale: 16 envs, a 64-d two-layer policy, four epochs of four minibatches,
    50 iterations: a few minutes on two cores."""
    cfg = fast(stage, num_envs or SMALL_ENVS, terrain)
    cfg.preset, cfg.iterations, cfg.checkpoint_every = "small", 50, 25
    cfg.policy = dataclasses.replace(
        cfg.policy,
        token_dim=64,
        encoder_hidden=(128,),
        terrain_hidden=(64,),
        heads=2,
        feedforward=128,
        output_hidden=(256, 256),
        critic_hidden=(256, 256),
        moe=dataclasses.replace(cfg.policy.moe, router_hidden=64),
    )
    cfg.ppo = dataclasses.replace(cfg.ppo, epochs=4, minibatches=4)
    cfg.evaluation = dataclasses.replace(cfg.evaluation, every=25)
    return cfg


PRESETS: dict[str, Callable[..., TrainConfig]] = {"paper": paper, "fast": fast, "wide": wide, "small": small}


def make_config(
    stage: Stage,
    preset: str,
    *,
    num_envs: int | None = None,
    iterations: int | None = None,
    seed: int = 0,
    variant: MoEVariant = "res_moe",
    bf16: bool = False,
    terrain: TerrainKind | None = None,
) -> TrainConfig:
    """A preset's configuration for a stage, with the command line's choices applied."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose from {', '.join(PRESETS)}")
    cfg = PRESETS[preset](stage, num_envs) if terrain is None else PRESETS[preset](stage, num_envs, terrain)
    cfg.policy.moe = dataclasses.replace(cfg.policy.moe, variant=variant)
    cfg.policy.kind = stage_policy_kind(stage, variant)
    cfg.ppo.bf16 = bf16
    set_seed(cfg, seed)
    if iterations is not None:
        cfg.iterations = iterations
    cfg.validate()
    return cfg
