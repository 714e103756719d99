"""Run under torchrun by tests/test_distributed.py: one rank of a data-parallel job.

    torchrun --nproc-per-node 2 tests/helpers/distributed_worker.py MODE OUT_DIR

MODE train:  a few PPO iterations of the small preset; each rank saves its policy to OUT/rank<r>.pt
MODE update: one PPO update on this rank's half of a fixed batch; saves the policy likewise and
             the averaged gradients of the first minibatch to OUT/grads<r>.pt
MODE fail:   rank 1 raises while loading motions (the job must stop with its message)
"""

import sys
from pathlib import Path

import torch

from farm_warp import quiet_warp
from farm_warp.utils.distributed import init_from_env, shutdown

SHAPES = {"self": (358,), "targets": (15, 433), "terrain": (256,)}


def fixed_batch(envs: int, horizon: int = 4):
    """The same rollout on every rank (and in the single-process reference)."""
    from farm_warp.policy import ActorCritic
    from farm_warp.ppo import RolloutStorage
    from farm_warp.training.presets import make_config

    torch.manual_seed(0)
    policy = ActorCritic(make_config("base", "small").policy, SHAPES, 69)
    g = torch.Generator().manual_seed(1)
    storage = RolloutStorage(horizon, envs, SHAPES, 69, torch.device("cpu"))
    for _ in range(horizon):
        obs = {k: torch.randn(envs, *v, generator=g) for k, v in SHAPES.items()}
        storage.add_observation(obs, torch.rand(envs, generator=g))
        actions, logp, value, _ = policy.act(obs, generator=g)
        storage.add_transition(
            actions,
            logp,
            value,
            torch.rand(envs, generator=g),
            torch.rand(envs, generator=g) < 0.2,
            torch.rand(envs, generator=g) < 0.1,
        )
    return policy, storage, torch.randn(envs, generator=g)


def update(policy, storage, last_values, dist):
    """One PPO update (full-batch minibatches); returns the policy and the gradients of the first
    minibatch as the optimiser saw them (averaged over ranks)."""
    from farm_warp.ppo import PPO, PPOConfig

    ppo = PPO(
        policy,
        PPOConfig(epochs=2, minibatches=1, actor_lr=1e-3, critic_lr=1e-3),
        torch.Generator().manual_seed(2),
        dist=dist,
    )
    seen = {}
    average = dist.average_gradients

    def recording(params):
        average(params)
        if not seen:
            seen.update({name: p.grad.clone() for name, p in policy.named_parameters() if p.grad is not None})

    dist.average_gradients = recording
    try:
        ppo.update(storage, last_values)
    finally:
        dist.average_gradients = average
    policy.update_normalizers(storage.obs, dist)
    return policy, seen


def half(storage, last_values, rank: int, world: int):
    """Rank r's envs of the fixed batch."""
    n = storage.rewards.shape[1] // world
    cols = slice(rank * n, (rank + 1) * n)
    from farm_warp.ppo import RolloutStorage

    part = RolloutStorage(storage.horizon, n, SHAPES, 69, torch.device("cpu"))
    for name in ("actions", "log_probs", "values", "rewards", "dones", "truncated", "labels"):
        getattr(part, name).copy_(getattr(storage, name)[:, cols])
    for k in part.obs:
        part.obs[k].copy_(storage.obs[k][:, cols])
    return part, last_values[cols]


def fail(out: Path) -> int:
    """The real CLI, with motion loading broken on rank 1 only."""
    import os

    from farm_warp import train

    if os.environ["RANK"] == "1":
        import farm_warp.motion.sources as sources

        def broken(*args, **kwargs):
            raise ValueError("motions unreadable on this rank")

        sources.load_motions = broken
    return train.main(["--num-envs", "2", "--iterations", "50", "--out", str(out), "--quiet"])


def main() -> int:
    mode, out = sys.argv[1], Path(sys.argv[2])
    quiet_warp()
    if mode == "fail":
        return fail(out)
    dist, device = init_from_env("cpu")
    try:
        if mode == "train":
            from farm_warp.motion.deepmimic import default_library
            from farm_warp.training.presets import make_config
            from farm_warp.training.runner import Trainer

            cfg = make_config("base", "small", num_envs=2, iterations=3)
            cfg.ppo.horizon = 8
            cfg.ppo.epochs = 2
            trainer = Trainer(
                cfg, default_library(progress=False).select(["walk", "run"]), device, out, progress=False, dist=dist
            )
            trainer.train()
            torch.save(trainer.policy.state_dict(), out / f"rank{dist.rank}.pt")
            torch.save(trainer.env.obs["self"].clone(), out / f"obs{dist.rank}.pt")
        elif mode == "update":
            policy, storage, last = fixed_batch(8)
            part, part_last = half(storage, last, dist.rank, dist.world_size)
            policy, grads = update(policy, part, part_last, dist)
            torch.save(policy.state_dict(), out / f"rank{dist.rank}.pt")
            torch.save(grads, out / f"grads{dist.rank}.pt")
        return 0
    finally:
        shutdown(dist)


if __name__ == "__main__":
    sys.exit(main())
