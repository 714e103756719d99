"""The training loop: rollouts in the tracking env, PPO updates, logs, checkpoints, exact resume."""

from __future__ import annotations

import dataclasses
import threading
import time
import warnings
from pathlib import Path

import torch

from farm_warp import skeleton as sk
from farm_warp.env import TrackingEnv
from farm_warp.motion.library import MotionLibrary
from farm_warp.policy.actor_critic import ActorCritic
from farm_warp.policy.files import (
    BaseWeightsError,
    CheckpointError,
    base_fingerprint,
    load_base_weights,
    load_policy_weights,
    load_strict,
    require_critic,
    save_checkpoint,
)
from farm_warp.ppo import PPO, RolloutStorage
from farm_warp.training.checkpoint import (
    Start,
    check_base,
    check_resumable,
    check_stage,
    checkpoint_config,
    resumed,
)
from farm_warp.training.config import TrainConfig
from farm_warp.training.logger import RunLogger
from farm_warp.training.monitor import score
from farm_warp.training.rollout_stats import RolloutStats
from farm_warp.training.weight_average import WeightAverage
from farm_warp.utils.configs import to_dict
from farm_warp.utils.distributed import SINGLE, Dist
from farm_warp.utils.interrupts import deferred_interrupt
from farm_warp.utils.progress import progress_bar

RANK_SEED_STRIDE = 1000  # rank r draws its action noise from seed + 1000 r


class Trainer:
    def __init__(
        self,
        cfg: TrainConfig,
        motions: MotionLibrary,
        device: str,
        out_dir: str | Path,
        start: Start | None = None,
        motion_specs: list[str] | None = None,
        progress: bool = True,
        dist: Dist = SINGLE,
        validation: MotionLibrary | None = None,
        split_file: str | None = None,
    ):
        """``start``: a new run (None), or one from a checkpoint (checkpoint.Start: resume it exactly,
        start from its policy, or fine-tune FARM from a base). ``validation``: clips held out of
        training, evaluated beside it (``val/*``); ``split_file``: the split they came from, kept in
        the checkpoint so that a resumed run still names it."""
        cfg.validate()
        resume = resumed(start)
        self.cfg = cfg
        self.dist = dist
        self.out_dir = Path(out_dir)
        self.motion_specs = list(motion_specs or [])
        self.split_file = split_file
        self.progress = progress and dist.is_main
        torch.manual_seed(cfg.seed)  # the same initial networks on every rank
        # Each rank samples its own episodes (num_envs is per rank). Bad actions are counted on the
        # device and raised at the rollout's one sync, not waited for at every env step.
        env_cfg = dataclasses.replace(cfg.env, seed=cfg.env.seed + dist.rank)
        self.env = TrackingEnv(env_cfg, motions, device, defer_action_check=True)
        self.device = self.env.torch_device
        self.manifest = self.env.motions.manifest()
        self.validation_manifest = validation.manifest() if validation is not None else []
        self.policy = ActorCritic(cfg.policy, self.env.observation_shapes, sk.NUM_DOFS).to(self.device)
        self.base_checkpoint_path: str | None = None
        self.base_fingerprint: str | None = None  # the base's weights (FARM): evaluate checks the pair
        if cfg.fine_tunes_a_base and resume is None:
            if start is not None and start.mode == "fine_tune":
                self._load_base(start.checkpoint)
            elif start is not None and start.mode == "init":  # a FARM run's policy (_init_from loads it below)
                self._keep_base_of(start.checkpoint)
            else:
                raise ValueError(
                    "a FARM run starts from a base policy (Start.fine_tune) or continues a FARM run's (Start.init_from)"
                )
        dist.broadcast_module(self.policy)
        self.generator = torch.Generator(device=self.device).manual_seed(cfg.seed + RANK_SEED_STRIDE * dist.rank)
        self.ppo = PPO(self.policy, cfg.ppo, self.generator, dist)
        self.storage = RolloutStorage(
            cfg.ppo.horizon, cfg.env.num_envs, self.policy.obs_shapes, sk.NUM_DOFS, self.device
        )
        actor = self.policy.actor
        self.stats = RolloutStats(
            cfg.env.num_envs, self.device, self.env.reward_terms, actor.routes, actor.route_name, dist
        )
        self._reset_counters()
        self.monitor = None
        if cfg.evaluation.every and dist.is_main:
            from farm_warp.training.monitor import build_monitor

            self.monitor = build_monitor(cfg.evaluation, self.env.motions, device, cfg.env, validation)
        self._fresh_run = resume is None  # a resumed run evaluated its start already
        if resume is not None:
            self.load_state_dict(resume)
        elif start is not None and start.mode == "init":
            self._init_from(start.checkpoint)
        # The exploration noise is this run's setting, not a learnt weight: without this, the
        # buffer loaded from a checkpoint would silently override `--set policy.log_std=...`.
        self.policy.log_std.fill_(cfg.policy.log_std)
        self.average = self._make_average(resume)  # the evaluated and saved weights, when averaging
        self.obs = self.env.obs
        self.logger = None
        if dist.is_main:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            self.logger = RunLogger(self.out_dir, resume_iteration=self.iteration if resume is not None else None)

    def _reset_counters(self) -> None:
        """A new run's counters, schedule state and evaluation decisions (a start from a checkpoint
        then takes what it carries over)."""
        self.iteration = 0
        self.env_steps = 0
        self.train_seconds = 0.0  # wall time of iterations and evaluations, carried over resumes
        self.eval_seconds = 0.0  # of which evaluations
        self.checkpoint_seconds = 0.0  # writing checkpoints (outside train_seconds)
        self.clip_weights = self.env.motions.weights.astype("float64")
        self.best_score: tuple[float, float] | None = None
        self._new_best = False  # the last evaluation beat every earlier one: save() writes best.pt
        self.last_eval: dict[str, float] = {}
        self.last_eval_at = 0  # the iteration of the full pass last_eval holds (the progress bar says it)
        self.last_eval_iteration = -1
        self.target_reached = False
        self.stop_reason: str | None = None
        self.resumable_stop = False  # stopped by stop_after_s or Ctrl-C, before the run's own end
        self.interrupted = False  # stopped by Ctrl-C (after a whole iteration, with a checkpoint)
        self._interrupt: threading.Event | None = None  # set by the first Ctrl-C while train() runs
        self._end: tuple | None = None  # (last iteration, start time, seconds allowed) while train() runs
        self._last_pass_full = True
        self._last_save = time.perf_counter()  # when a checkpoint was last written (checkpoint_every_min)

    # ------------------------------------------------------------------ the loop
    def train(self, iterations: int | None = None, stop_after_s: float | None = None) -> dict[str, float]:
        """Train to ``iterations`` (default: the config's), the target success rate, the config's
        time limit, or ``stop_after_s`` seconds of this call, whichever comes first; the reason
        is left in ``stop_reason`` (None when the iterations ran out). The last iteration always
        carries an evaluation of the final policy. A first Ctrl-C ends the run after the current
        iteration with a checkpoint, and without that evaluation (``interrupted``)."""
        last = iterations or self.cfg.iterations
        self._end = (last, time.perf_counter(), stop_after_s)
        bar = progress_bar(
            total=last, initial=self.iteration, desc=f"{self.cfg.stage} training", unit="it", disable=not self.progress
        )
        values: dict[str, float] = {}
        self._last_save = time.perf_counter()
        when = "stopping after this iteration, with a checkpoint that --resume continues"
        try:
            with deferred_interrupt(when) as self._interrupt:
                if self._fresh_run and self.cfg.evaluation.every and self.last_eval_iteration != self.iteration:
                    self._evaluate_and_log()  # the starting policy: where the learning curve starts
                while self.iteration < last and self.stop_reason is None:
                    values = self.train_iteration()
                    bar.set_postfix(self._postfix(values))
                    bar.update(1)
                    finished = self.stop_reason is not None or self.iteration == last
                    if (
                        self.iteration % self.cfg.checkpoint_every == 0
                        or finished
                        or self._new_best
                        or self._save_due()
                    ):
                        self.save()
        finally:
            self._interrupt = None
            bar.close()
            self._end = None
            if self.logger is not None:
                self.logger.close()
        return {**self.last_eval, **values}

    def _save_due(self) -> bool:
        """Whether checkpoint_every_min has passed since the last save (rank 0's clock decides for
        every rank: all of them take part in a save)."""
        minutes = self.cfg.checkpoint_every_min
        due = minutes is not None and time.perf_counter() - self._last_save >= 60.0 * minutes
        if self.dist.enabled:
            due = bool(self.dist.from_main({"due": torch.tensor(float(due), device=self.device)})["due"] > 0)
        return due

    def _check_stop(self) -> None:
        """Inside train(): set ``stop_reason`` when this iteration is the last one. Under torchrun the
        clock rules and Ctrl-C are rank 0's decisions: each rank's clock differs a little, and ranks
        that stopped on different iterations would wait for each other forever."""
        if self._end is None:
            return
        last, started, stop_after_s = self._end
        limit = self.cfg.time_limit_min
        time_up, stop_after, asked = self._shared_flags(
            limit is not None and self.train_seconds >= 60.0 * limit,
            stop_after_s is not None and time.perf_counter() - started >= stop_after_s,
            self._interrupt is not None and self._interrupt.is_set(),
        )
        ending = self.iteration >= last  # the run's own end: nothing is left to resume
        if self.target_reached:
            self.stop_reason = f"target success {self.cfg.evaluation.target_success:g} reached"
        elif time_up:
            self.stop_reason = f"time limit of {limit:g} min reached"
        elif stop_after and not ending:
            self.stop_reason = f"stopped after {stop_after_s / 60:.1f} min (resume to continue)"
            self.resumable_stop = True
        elif asked and not ending:
            self.stop_reason = "interrupted by Ctrl-C (resume to continue)"
            self.resumable_stop = self.interrupted = True

    def _shared_flags(self, *flags: bool) -> list[bool]:
        """``flags`` as rank 0 has them, on every rank (a collective under torchrun, every iteration)."""
        if not self.dist.enabled:
            return list(flags)
        values = torch.tensor([float(f) for f in flags], device=self.device)
        return [v > 0 for v in self.dist.from_main({"flags": values})["flags"].tolist()]

    def _postfix(self, values: dict[str, float]) -> dict[str, str]:
        post = {"env-steps/s": f"{values['perf/env_steps_per_s']:.0f}", "reward": f"{values['train/reward']:.3f}"}
        if self.last_eval:  # the deterministic pass is the headline; rollout episodes are length-biased
            post["eval at"] = f"it {self.last_eval_at}"
            post["eval success"] = f"{self.last_eval['eval/success']:.2f}"
            post["eval MPJPE_g"] = f"{self.last_eval['eval/mpjpe_g_all_mm']:.0f}mm"
            post["eval survived"] = f"{self.last_eval['eval/survived_share']:.2f}"
        else:
            post["ep_len"] = f"{values['episode/length']:.1f}"
        return post

    def train_iteration(self) -> dict[str, float]:
        t0 = time.perf_counter()
        stats = self.rollout()
        self.env.update_start_bins()  # where the next rollout's episodes start
        self._sync()
        t1 = time.perf_counter()
        update = self.ppo.update(self.storage, self.bootstrap_values())
        if not self.cfg.fine_tunes_a_base:  # a fine-tuned policy keeps its base's observation statistics
            self.policy.update_normalizers(self.storage.obs, self.dist)
        if self.average is not None:
            self.average.update(self.policy)
        self._sync()
        t2 = time.perf_counter()
        self.storage.clear()
        self.iteration += 1
        steps = self.cfg.ppo.horizon * self.cfg.env.num_envs * self.dist.world_size
        self.env_steps += steps
        values = {**stats, **{f"loss/{k}" if "loss" in k else f"ppo/{k}": v for k, v in update.items()}}
        values.update(
            {
                "perf/env_steps_per_s": steps / (t2 - t0),
                "perf/rollout_s": t1 - t0,
                "perf/update_s": t2 - t1,
                "env_steps": float(self.env_steps),
            }
        )
        self.train_seconds += t2 - t0
        every = self.cfg.evaluation.every
        if every and self.iteration % every == 0:  # the schedule's pass (sampled or full)
            values.update(self._evaluate())
        self._check_stop()
        final = self._end is not None and (self.stop_reason is not None or self.iteration == self._end[0])
        # Ctrl-C stops without the final pass: it changes no state that a resumed run reads.
        if (
            every
            and final
            and not self.interrupted
            and (self.last_eval_iteration != self.iteration or not self._last_pass_full)
        ):
            # The final policy's numbers over every clip, not a stale or sampled pass. It leaves the
            # sampling weights alone, so that a run cut into segments samples exactly the episodes
            # of an uncut one.
            values.update(self._evaluate(reweight=False, full=True))
        values["time/train_min"] = self.train_seconds / 60.0
        values["time/eval_min"] = self.eval_seconds / 60.0
        values["time/checkpoint_min"] = self.checkpoint_seconds / 60.0
        if self.logger is not None:
            self.logger.log(self.iteration, values)
        return values

    # ------------------------------------------------------------------ evaluation
    @property
    def evaluated_policy(self) -> ActorCritic:
        """The weights the evaluation judges and checkpoints hold as ``policy``: the average, if any."""
        return self.average.model if self.average is not None else self.policy

    def _evaluate(self, reweight: bool = True, full: bool | None = None) -> dict[str, float]:
        """The deterministic pass (rank 0), then every rank's clip weights and the stop decision.
        The target and the best checkpoint are judged on full passes only (every training clip)."""
        t0 = time.perf_counter()
        self.last_eval_iteration = self.iteration
        values: dict[str, float] = {}
        # Rank 0's decisions, by name, shared by every rank (all of them must take part in the next
        # save and in any extra final pass).
        decided = {
            "clip_weights": torch.zeros(self.env.motions.num_clips, dtype=torch.float64, device=self.device),
            "target_reached": torch.zeros((), device=self.device),
            "new_best": torch.zeros((), device=self.device),
            "full": torch.zeros((), device=self.device),
        }
        if self.monitor is not None:
            full = self.monitor.next_is_full() if full is None else full
            # The final pass (reweight=False) leaves the monitor's schedule and per-clip results as
            # they were, so that a run cut into segments continues as an uncut one would.
            values = self.monitor.evaluate(
                self.evaluated_policy, speed=self.cfg.evaluation_speed, full=full, keep=reweight
            )
            decided["full"].fill_(float(full))
            decided["clip_weights"].copy_(torch.as_tensor(self.monitor.clip_weights()))
            if full:
                self.last_eval, self.last_eval_at = values, self.iteration
                target = self.cfg.evaluation.target_success
                decided["target_reached"].fill_(float(target is not None and values["eval/success"] >= target - 1e-9))
                if self.best_score is None or score(values) > self.best_score:
                    self.best_score = score(values)
                    decided["new_best"].fill_(1.0)
        decided = self.dist.from_main(decided)
        if reweight and self.cfg.evaluation.reweight_clips:
            self.clip_weights = decided["clip_weights"].cpu().numpy()
            self.env.set_clip_weights(self.clip_weights)
        self.target_reached = bool(decided["target_reached"] > 0)
        self._new_best = bool(decided["new_best"] > 0)
        self._last_pass_full = bool(decided["full"] > 0)
        seconds = time.perf_counter() - t0
        self.train_seconds += seconds
        self.eval_seconds += seconds
        values["time/eval_s"] = seconds
        return values

    def _evaluate_and_log(self) -> None:
        """The evaluation before a new run's first iteration, logged as its own row (and saved as the
        best so far)."""
        values = self._evaluate()
        values.update({"env_steps": float(self.env_steps), "time/train_min": self.train_seconds / 60.0})
        if self.logger is not None:
            self.logger.log(self.iteration, values)
        if self._new_best:
            self.save()

    @torch.no_grad()
    def bootstrap_values(self) -> torch.Tensor:
        """Raw value estimates of the observations after the rollout (GAE's last values)."""
        return self.policy.value_norm.denormalize(self.policy.value(self.policy.normalize(self.obs)).float())

    @torch.no_grad()
    def rollout(self) -> dict[str, float]:
        env, policy, storage, stats = self.env, self.policy, self.storage, self.stats
        routes = policy.actor.routes > 0
        labels = policy.actor.label_source  # the env info the actor's auxiliary loss learns from, if any
        stats.begin()
        env.nonfinite_action_steps.zero_()
        obs = self.obs
        for _ in range(self.cfg.ppo.horizon):
            storage.add_observation(obs, env.info[labels] if labels else None)
            actions, log_prob, value, aux = self.ppo.act(obs)
            raw_value = policy.value_norm.denormalize(value)
            obs, reward, terminated, truncated, info = env.step(actions)
            storage.add_transition(actions, log_prob, raw_value, reward, terminated, truncated)
            stats.step(reward, terminated, truncated, info, policy.actor.route(aux) if routes else None)
        self.obs = obs
        extra = {"nonfinite": env.nonfinite_action_steps}
        if env.start_bins is not None:  # the distribution this rollout's starts were drawn from
            extra["start_stats"] = env.start_bins.stats
        values, totals = stats.end(extra)  # over all ranks (one host sync per rollout)
        if totals["nonfinite"] > 0:
            raise FloatingPointError(
                f"the policy produced NaN or inf actions in {totals['nonfinite']:.0f} env-steps of iteration "
                f"{self.iteration + 1}'s rollout; stopped before updating on them (the last checkpoint in "
                f"{self.out_dir} is intact; a lower learning rate or --set ppo.max_grad_norm may help)"
            )
        if "start_stats" in totals:  # each rank draws from its own bins: the ranks' mean
            entropy, top = (v / self.dist.world_size for v in totals.vector("start_stats"))
            values["starts/entropy"] = entropy
            values["starts/top10_share"] = top
        return values

    # ------------------------------------------------------------------ checkpoints
    def save(self) -> Path | None:
        """Write a checkpoint (rank 0; every rank takes part: each rank's env and RNG state is kept)."""
        started = time.perf_counter()
        try:
            return self._save()
        finally:
            self._last_save = time.perf_counter()
            self.checkpoint_seconds += self._last_save - started

    def _save(self) -> Path | None:
        per_rank = {
            "env": self.env.state_dict(),
            "generator": self.generator.get_state(),
            "episode_return": self.stats.episode_return.cpu(),
        }
        ranks = self.dist.gather_to_main(per_rank)
        new_best, self._new_best = self._new_best, False  # on every rank: they decide saves together
        if not self.dist.is_main:
            return None
        payload = self.state_dict(ranks)
        ckpt_dir = self.out_dir / "checkpoints"
        path = save_checkpoint(ckpt_dir / "latest.pt", payload)
        if self.cfg.keep_checkpoints and self.iteration % self.cfg.checkpoint_every == 0:
            save_checkpoint(ckpt_dir / f"iter_{self.iteration:06d}.pt", payload)
        if new_best:
            save_checkpoint(ckpt_dir / "best.pt", payload)
        return path

    def state_dict(self, ranks: list[dict]) -> dict:
        """What a training checkpoint holds: everything :meth:`load_state_dict` restores to
        continue exactly, and what evaluate, export and new runs rebuild the policy from.
        ``ranks``: every process's env state, noise generator and running episode returns."""
        payload = {
            "config": to_dict(self.cfg),
            "policy": self.evaluated_policy.state_dict(),  # what evaluate, export and new runs load
            "ppo": self.ppo.state_dict(),
            "iteration": self.iteration,
            "env_steps": self.env_steps,
            "rng": {"torch": torch.get_rng_state()},
            "ranks": ranks,
            "obs_shapes": {k: list(v) for k, v in self.env.observation_shapes.items()},
            "action_dim": sk.NUM_DOFS,
            "motion_specs": self.motion_specs,
            "motion_manifest": self.manifest,
            "validation_manifest": self.validation_manifest,
            "split_file": self.split_file,
            "base_checkpoint": self.base_checkpoint_path,
            "base_fingerprint": self.base_fingerprint,
            "train_seconds": self.train_seconds,
            "eval_seconds": self.eval_seconds,
            "checkpoint_seconds": self.checkpoint_seconds,
            "monitor": self.monitor.state_dict() if self.monitor is not None else None,
            "clip_weights": torch.as_tensor(self.clip_weights),
            "best_score": list(self.best_score) if self.best_score is not None else None,
            "eval": dict(self.last_eval),
            "eval_iteration": self.last_eval_at,
        }
        if self.average is not None:  # the optimiser's own weights, which a resumed run continues from
            payload["policy_train"] = self.policy.state_dict()
        return payload

    def load_state_dict(self, ckpt: dict) -> None:
        """Continue the run ``ckpt`` was saved from, exactly (same motions, same process count;
        with another process count the networks and optimisers continue, the envs start anew).
        The weight average, made after this, takes its own weights from ``ckpt`` too."""
        check_resumable(ckpt, self.manifest)
        raw = "policy_train" if "policy_train" in ckpt else "policy"  # the raw weights, when it averaged
        load_strict(self.policy, ckpt[raw], f"the checkpoint's {raw}")
        self.ppo.load_state_dict(ckpt["ppo"])
        self.iteration = int(ckpt["iteration"])
        self.env_steps = int(ckpt["env_steps"])
        self.train_seconds = float(ckpt.get("train_seconds", 0.0))
        self.eval_seconds = float(ckpt.get("eval_seconds", 0.0))
        self.checkpoint_seconds = float(ckpt.get("checkpoint_seconds", 0.0))
        if self.monitor is not None and ckpt.get("monitor") is not None:
            self.monitor.load_state_dict(ckpt["monitor"])
        self.last_eval = dict(ckpt.get("eval") or {})
        self.last_eval_at = int(ckpt.get("eval_iteration", ckpt["iteration"]))
        self.best_score = tuple(ckpt["best_score"]) if ckpt.get("best_score") is not None else None
        if "clip_weights" in ckpt:
            self.clip_weights = ckpt["clip_weights"].double().numpy()
            self.env.set_clip_weights(self.clip_weights)
        torch.set_rng_state(ckpt["rng"]["torch"])
        ranks = ckpt["ranks"]
        if len(ranks) == self.dist.world_size:  # the same number of processes: continue exactly
            mine = ranks[self.dist.rank]
            self.generator.set_state(mine["generator"])
            self.env.load_state_dict(mine["env"])
            self.stats.episode_return.copy_(mine["episode_return"].to(self.device))
        elif self.dist.is_main:
            warnings.warn(
                f"{ckpt.get('path', 'checkpoint')}: saved by {len(ranks)} processes, resumed by "
                f"{self.dist.world_size}: the networks and optimisers continue, the envs start new episodes",
                stacklevel=3,
            )
        self.base_checkpoint_path = ckpt.get("base_checkpoint")
        self.base_fingerprint = ckpt.get("base_fingerprint")

    def _init_from(self, ckpt: dict) -> None:
        """A new run from another run's policy and normalisers (a weights-only file will do), with
        a fresh optimiser and episodes. The counters go on, so that minutes and env-steps count
        all the training the policy has had."""
        check_stage(ckpt, self.cfg.policy.kind)
        require_critic(ckpt, "--init-from")
        load_policy_weights(self.policy, ckpt, hint=" (was it trained with another preset?)")
        self.iteration = int(ckpt.get("iteration", 0))
        self.env_steps = int(ckpt.get("env_steps", 0))
        self.train_seconds = float(ckpt.get("train_seconds", 0.0))

    def _keep_base_of(self, ckpt: dict) -> None:
        """A new FARM run from an earlier FARM run's policy (actor and critic, --init-from): the
        same variant, and the base it was fine-tuned from, recorded again for evaluate's check.
        Every segment of a FARM run whose checkpoint cannot travel (a call returns 64 MiB; the
        ``wide`` stage's is over 150 MB) goes on this way, from its exported pair."""
        where = ckpt.get("path", "checkpoint")
        cfg = checkpoint_config(ckpt)
        if not cfg.fine_tunes_a_base or ckpt.get("base_fingerprint") is None:
            raise CheckpointError(
                where, "is not a FARM run's policy: a FARM run starts from a base with --base-checkpoint"
            )
        if cfg.policy.moe.variant != self.cfg.policy.moe.variant:
            raise CheckpointError(
                where,
                f"is FARM variant {cfg.policy.moe.variant!r}, and this run trains {self.cfg.policy.moe.variant!r}",
            )
        self.base_checkpoint_path = ckpt.get("base_checkpoint")
        self.base_fingerprint = str(ckpt["base_fingerprint"])

    def _load_base(self, base: dict) -> None:
        """FARM's start: the base policy into the policy kind's base; its fingerprint is recorded."""
        check_base(base, self.env.observation_shapes, self.policy.actor.base_kind)
        where = base.get("path", "base checkpoint")
        critic = "critic_missing" not in base
        if not critic:
            warnings.warn(
                f"{where}: "
                + base.get("critic_missing_why", f"its critic ({base['critic_missing']}) is not beside it")
                + "; the critic starts from new weights (the actor and normalisers are the base's)",
                stacklevel=3,
            )
        try:
            load_base_weights(self.policy, base["policy"], critic=critic)
        except BaseWeightsError as e:
            raise CheckpointError(where, f"{e} (was it trained with another preset?)") from None
        self.base_checkpoint_path = where
        self.base_fingerprint = base_fingerprint(base["policy"])

    def _make_average(self, resume: dict | None) -> WeightAverage[ActorCritic] | None:
        """The weight average (cfg.weight_average_decay), made after the policy is loaded; a resumed
        run's own average when its checkpoint kept one (``policy_train`` beside it)."""
        decay = self.cfg.weight_average_decay
        average = WeightAverage(self.policy, decay) if decay > 0 else None
        if resume is None:
            return average
        kept = "policy_train" in resume
        if average is not None and kept:
            load_strict(average.model, resume["policy"], "the checkpoint's averaged policy")
        elif (average is not None or kept) and self.dist.is_main:
            warnings.warn(
                f"{resume.get('path', 'checkpoint')}: "
                + (
                    "saved without weight averaging: the average starts from its weights now"
                    if average
                    else "saved with weight averaging, resumed without: training goes on from its raw weights and the "
                    "average is dropped (its best score came from the average)"
                ),
                stacklevel=3,
            )
        return average

    def _sync(self) -> None:
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
