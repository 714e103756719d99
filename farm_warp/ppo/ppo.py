"""PPO update for the ActorCritic, with the actor's own auxiliary loss (FARM: the router's) in
the actor objective."""

from __future__ import annotations

import contextlib
import math
import warnings

import torch

from farm_warp.policy.actor_critic import ActorCritic
from farm_warp.ppo import losses
from farm_warp.ppo.config import PPOConfig
from farm_warp.ppo.storage import RolloutStorage, split_obs
from farm_warp.utils.distributed import SINGLE, Dist

STEP_STATS = ("actor_loss", "critic_loss", "clip_fraction", "approx_kl")  # then the actor's aux_stats


def _compiled(fn):
    """``torch.compile(fn)`` for fixed shapes."""
    with warnings.catch_warnings():  # torch's own inductor import uses a deprecated decorator
        warnings.filterwarnings("ignore", message=".*torch.jit.script_method.*", category=DeprecationWarning)
        return torch.compile(fn, dynamic=False)


class PPO:
    def __init__(
        self,
        policy: ActorCritic,
        cfg: PPOConfig,
        generator: torch.Generator,
        dist: Dist = SINGLE,
    ):
        cfg.validate()
        cfg.check_static_shapes(type(policy.actor), policy.cfg)
        self.dist = dist  # data-parallel: gradients and batch statistics are averaged over ranks
        self.policy = policy
        self.cfg = cfg
        self.generator = generator
        self.stat_names = (*STEP_STATS, *policy.actor.aux_stats)
        self.actor_params = policy.trainable_actor_parameters()
        self.critic_params = list(policy.critic.parameters())
        if policy.log_std.device.type == "cuda":
            torch.backends.cuda.matmul.allow_tf32 = cfg.tf32
            torch.backends.cudnn.allow_tf32 = cfg.tf32
        fused = policy.log_std.device.type == "cuda"  # one kernel per step for all parameters
        self.actor_opt = torch.optim.Adam(self.actor_params, lr=cfg.actor_lr, fused=fused)
        self.critic_opt = torch.optim.Adam(self.critic_params, lr=cfg.critic_lr, fused=fused)
        # Forward, loss and (through AOTAutograd) backward as one compiled graph; the minibatch
        # shape is fixed, so it compiles once per update size.
        self._loss = _compiled(self.minibatch_loss) if cfg.compile else self.minibatch_loss
        # The rollout's forward: the env count is fixed, so it compiles once.
        self._act = _compiled(policy.act_with_noise) if cfg.compile_rollout else policy.act_with_noise

    def autocast(self):
        device = self.policy.log_std.device
        if self.cfg.bf16 and device.type == "cuda":
            return torch.autocast("cuda", dtype=torch.bfloat16)
        return contextlib.nullcontext()

    @torch.no_grad()
    def act(self, obs: dict[str, torch.Tensor]):
        """The rollout's ``ActorCritic.act``: the noise from the run's generator, the rest in the
        networks' precision (compiled with ``cfg.compile_rollout``)."""
        noise = self.policy.exploration_noise(obs["self"].shape[0], self.generator)
        with self.autocast():
            return self._act(obs, noise)

    def returns(self, storage: RolloutStorage, last_values: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        rewards = losses.bootstrap_truncations(storage.rewards, storage.values, storage.truncated, self.cfg.gamma)
        return losses.gae(rewards, storage.values, storage.dones, last_values, self.cfg.gamma, self.cfg.lam)

    def update(self, storage: RolloutStorage, last_values: torch.Tensor) -> dict[str, float]:
        """last_values: raw value estimates of the observations after the rollout. Returns the
        update's means of ``stat_names`` and the raw advantages' standard deviation."""
        cfg = self.cfg
        batch, advantage_std = self.prepare(storage, last_values)
        total = batch["adv"].shape[0]
        size = self.minibatch_size(total)
        sums = torch.zeros(
            len(self.stat_names), dtype=torch.float64, device=batch["adv"].device
        )  # no syncs in the loop
        count = 0
        for _ in range(cfg.epochs):
            order = torch.randperm(total, device=batch["adv"].device, generator=self.generator)
            for start in range(0, total - size + 1, size):
                sums += self.step(batch, order[start : start + size])
                count += 1
        means = self.dist.all_reduce_sum(sums / count) / self.dist.world_size
        stats = dict(zip(self.stat_names, means.tolist(), strict=True))  # the update's one host sync
        bad = [k for k, v in stats.items() if not math.isfinite(v)]
        if bad:  # raised before the caller saves the weights these steps made non-finite
            raise FloatingPointError(
                f"the PPO update's {', '.join(bad)} are not finite: NaN or inf in the "
                "networks, their inputs or the advantages"
            )
        return {**stats, "advantage_std": float(advantage_std)}

    def minibatch_size(self, total: int) -> int:
        """Samples per gradient step: the rollout's ``total`` split into ``cfg.minibatches``."""
        return max(total // self.cfg.minibatches, 1)

    def prepare(self, storage: RolloutStorage, last_values: torch.Tensor) -> tuple[dict, torch.Tensor]:
        """The rollout as flat training samples (advantages, normalised returns and old values),
        updating the value normaliser; and the raw advantages' standard deviation (on device).

        The observation normalisers hold still during an update, and so does a frozen part of
        the actor: the observations are normalised once here, and the actor's
        ``frozen_features`` computed once, rather than in every minibatch of every epoch. Each
        step sees the same numbers as if it computed them itself. The observations stay side by
        side (``obs_flat``, the storage's layout), so that a minibatch gathers them in one
        indexing and the critic reads its rows without a concatenation."""
        advantages, returns = self.returns(storage, last_values)
        self.policy.value_norm.update(returns, self.dist)
        if list(storage.obs_shapes.items()) != list(self.policy.obs_shapes.items()):
            raise ValueError(
                f"the rollout storage holds observations {storage.obs_shapes}, the policy reads "
                f"{self.policy.obs_shapes} (in this order)"
            )
        obs_flat = self.policy.normalize_flat(storage.flat("obs_flat"))
        batch = {
            "obs_flat": obs_flat,
            "frozen": self.frozen_features(split_obs(obs_flat, storage.obs_shapes)),
            "actions": storage.flat("actions"),
            "old_logp": storage.flat("log_probs"),
            "labels": storage.flat("labels"),
            "adv": self._normalized_advantages(advantages).flatten(),
            "ret_n": self.policy.value_norm(returns).flatten(),
            "old_v_n": self.policy.value_norm(storage.values).flatten(),
        }
        return batch, advantages.std()

    @torch.no_grad()
    def frozen_features(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """The actor's ``frozen_features`` of every sample ({} where it has none), computed a
        minibatch at a time (the memory of one forward) in the update's precision."""
        total = next(iter(obs.values())).shape[0]
        size = self.minibatch_size(total)
        chunks = []
        for start in range(0, total, size):
            with self.autocast():
                part = self.policy.actor.frozen_features(
                    {k: v[start : start + size].contiguous() for k, v in obs.items()}
                )
            if part is None:
                return {}
            chunks.append(part)
        return {k: torch.cat([c[k] for c in chunks]) for k in chunks[0]}

    def step(self, batch: dict, idx: torch.Tensor) -> torch.Tensor:
        """One gradient step on the samples ``idx`` of ``batch``; its statistics (``stat_names``)
        as a device tensor, so that the update loop never waits for the GPU."""
        cfg = self.cfg
        total_loss, stats = self._loss(*self.minibatch(batch, idx))
        self.actor_opt.zero_grad(set_to_none=True)
        self.critic_opt.zero_grad(set_to_none=True)
        total_loss.backward()
        self.dist.average_gradients(self.actor_params + self.critic_params)
        torch.nn.utils.clip_grad_norm_(self.actor_params, cfg.max_grad_norm, foreach=True)
        torch.nn.utils.clip_grad_norm_(self.critic_params, cfg.max_grad_norm, foreach=True)
        self.actor_opt.step()
        self.critic_opt.step()
        return stats.double()

    @staticmethod
    def minibatch(batch: dict, idx: torch.Tensor) -> tuple:
        """The samples ``idx`` of ``batch`` (from ``prepare``), as ``minibatch_loss``'s arguments."""
        keys = ("obs_flat", "actions", "adv", "old_logp", "old_v_n", "ret_n", "labels")
        frozen = {k: v[idx] for k, v in batch["frozen"].items()} or None
        return (frozen, *(batch[k][idx] for k in keys))

    def minibatch_loss(
        self,
        frozen: dict | None,
        obs_flat: torch.Tensor,
        actions: torch.Tensor,
        adv: torch.Tensor,
        old_logp: torch.Tensor,
        old_v_n: torch.Tensor,
        ret_n: torch.Tensor,
        labels: torch.Tensor,
    ):
        """The loss of one minibatch (actor + the actor's auxiliary loss + critic) and its
        ``stat_names``, from the normalised observations side by side (and the actor's frozen
        features) through both networks: the part of a step ``cfg.compile`` compiles."""
        cfg, policy = self.cfg, self.policy
        with self.autocast():  # the losses in the samples' precision, whatever the networks ran in
            # contiguous keys: a strided view would take another matmul path (other rounding)
            obs = {k: v.contiguous() for k, v in split_obs(obs_flat, policy.obs_shapes).items()}
            mean, aux = policy.actor_mean(obs, frozen)
            value = policy.value_flat(obs_flat).to(adv.dtype)
        logp = policy.distribution(mean.to(adv.dtype)).log_prob(actions).sum(-1)
        actor_loss, clip_frac = losses.surrogate_loss(logp, old_logp, adv, cfg.clip)
        aux_loss, aux_stats = policy.actor.auxiliary_loss(aux, labels)
        if cfg.bounds_loss_coef > 0:
            actor_loss = actor_loss + cfg.bounds_loss_coef * losses.bounds_loss(aux["pre_tanh"])
        c_loss = losses.value_loss(value, old_v_n, ret_n, cfg.value_clip)
        kl = (old_logp - logp).mean()
        stats = torch.cat([torch.stack([actor_loss, c_loss, clip_frac, kl]).detach(), aux_stats.to(adv.dtype)])
        return actor_loss + aux_loss + c_loss, stats

    def _normalized_advantages(self, advantages: torch.Tensor) -> torch.Tensor:
        if not self.dist.enabled:
            return losses.normalize_advantages(advantages)
        a = advantages.double()
        m = self.dist.all_reduce_sum(torch.stack([a.new_tensor(float(a.numel())), a.sum(), a.pow(2).sum()]))
        mean = m[1] / m[0]
        std = torch.sqrt((m[2] / m[0] - mean**2).clamp_min(0) * m[0] / (m[0] - 1))  # unbiased, as torch.std
        return ((a - mean) / (std + 1e-8)).to(advantages.dtype)

    def state_dict(self) -> dict:
        return {"actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
