"""PPO hyper-parameters."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class PPOConfig:
    horizon: int = 32  # env steps per rollout
    epochs: int = 5
    minibatches: int = 4
    gamma: float = 0.99
    lam: float = 0.95
    clip: float = 0.2
    value_clip: float = 0.2  # in normalised value units
    max_grad_norm: float = 1.0
    bounds_loss_coef: float = 0.0  # penalty on pre-tanh action means beyond +-1 (ProtoMotions: 10)
    actor_lr: float = 2e-5  # base training (FARM fine-tuning: 1e-5)
    critic_lr: float = 1e-4  # base training (FARM fine-tuning: 5e-5)
    bf16: bool = False  # autocast the networks in bf16 on CUDA
    tf32: bool = True  # fp32 matmuls on CUDA tensor cores (TF32); False for strict fp32
    compile: bool = False  # torch.compile each minibatch's forward, loss and backward (eager when False)
    # torch.compile the rollout's policy forward (normalisers, actor, critic, log-probabilities);
    # the exploration noise is still drawn eagerly from the run's generator, so the episodes agree
    compile_rollout: bool = False

    def validate(self) -> None:
        if self.horizon < 1 or self.epochs < 1 or self.minibatches < 1:
            raise ValueError("PPOConfig: horizon, epochs and minibatches must be >= 1")
        if not (0 < self.gamma <= 1 and 0 <= self.lam <= 1):
            raise ValueError("PPOConfig: need 0 < gamma <= 1 and 0 <= lam <= 1")

    def check_static_shapes(self, actor_class, policy_cfg) -> None:
        """Refuse to compile (the update or the rollout's forward) a policy whose shapes change
        from call to call (``Actor.dynamic_shapes``), naming the setting."""
        keys = [key for key in ("compile", "compile_rollout") if getattr(self, key)]
        problem = actor_class.dynamic_shapes(policy_cfg) if keys else None
        if problem:
            names, sets = " and ".join(f"ppo.{k}" for k in keys), " ".join(f"--set ppo.{k}=false" for k in keys)
            raise ValueError(
                f"{names} need{'s' if len(keys) == 1 else ''} a policy with static shapes: {problem} (or {sets})"
            )
