"""Batched motion-tracking environment: Newton world + motion library + Warp kernels, torch API.

    env = TrackingEnv(EnvConfig(num_envs=16), motions, device="cpu")
    obs = env.reset()                       # {"self": (N, 358), "targets": (N, K, 433), "terrain": (N, 256)}
    obs, reward, terminated, truncated, info = env.step(actions)   # actions (N, 69) in [-1, 1]

One step: PD control and the physics substeps, advance motion time by dt * v, reward and
termination against the reference, reset of the done envs (reference state init),
observations. Everything runs in Warp kernels on the env's device, replayed as captured
graphs (CUDA graphs, or Warp's CPU graphs; an engine that steps on the host, such as MuJoCo's
C engine, runs between them). The returned tensors are views of the env's buffers, valid
until the next step: copy what you keep.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch
import warp as wp

from farm_warp import skeleton as sk
from farm_warp.articulation.humanoid import (
    COORDS_PER_WORLD,
    DOFS_PER_WORLD,
    HumanoidWorlds,
    check_action_shape,
    resolve_device,
)
from farm_warp.articulation.step_graph import Segment, StepGraph
from farm_warp.env.config import EnvConfig
from farm_warp.env.start_bins import StartBins
from farm_warp.env.terrain import Terrain
from farm_warp.kernels import episodes as ep
from farm_warp.kernels import observations as obs_kernels
from farm_warp.kernels import rewards as reward_kernels
from farm_warp.kernels import terrain as terrain_kernels
from farm_warp.motion.library import MotionLibrary
from farm_warp.motion.reference import Reference
from farm_warp.utils.names import listed


class TrackingEnv:
    def __init__(
        self, config: EnvConfig, motions: MotionLibrary, device: str | None = "cpu", defer_action_check: bool = False
    ):
        """``defer_action_check``: with ``config.check_actions``, count the env-steps with NaN / inf
        actions in ``nonfinite_action_steps`` (on the device) instead of raising at once, so that
        ``step`` never waits for the device; the caller reads the count at its own sync."""
        config.validate()
        self.config = cfg = config
        self.defer_action_check = defer_action_check
        self.device = resolve_device(device)
        self.torch_device = torch.device(wp.device_to_torch(self.device))
        if self.device.is_cuda:
            # Torch work (the policy, PPO) runs on Warp's stream: ordered with the env's kernels.
            torch.cuda.set_stream(wp.stream_to_torch(self.device.stream))
        self.num_envs = n = cfg.num_envs
        self.nonfinite_action_steps = torch.zeros((), dtype=torch.int64, device=self.torch_device)
        self.motions = motions.to(str(self.device))
        self.terrain = Terrain(cfg.terrain, str(self.device))
        self.dt = cfg.sim.control_dt
        self.art = HumanoidWorlds(
            n,
            str(self.device),
            dataclasses.replace(cfg.sim, use_graph=False),
            add_ground=self.terrain.add_to,
            pd_reference=cfg.residual_actions,
        )
        self._allocate_episodes()
        arrays = self.art.arrays
        self.reference = Reference(
            self.motions,
            (self._clip, self._time, self._speed),
            cfg.future_frames,
            self.dt,
            self._origin,
            self.terrain.grid if self.terrain.rough else None,
            (arrays.reference_q, arrays.reference_qd) if cfg.residual_actions else None,
        )
        self.now, self.targets = self.reference.now, self.reference.targets
        # Hinge angles of the reference at each env's current time: PD targets that replay the clip.
        self.reference_joint_q = self.reference.torch["joint_q"]
        self.reward_terms = tuple(cfg.reward.terms())  # the names of info["reward_terms"]' columns
        self._allocate_outputs()
        self._reward_kernel = reward_kernels.tracking_reward_kernel(self.reward_terms)
        self._tracking_state = self._make_tracking_state()
        self._reward_params = self._make_reward_params(auto_reset=cfg.auto_reset)
        self._measure_params = self._make_reward_params(auto_reset=False)
        self._start_params = self._make_start_params()

        self.reset()
        state = self._save_episode_state() if cfg.sim.use_graph else None
        steps = [*self.art.segments(), Segment(self._after_physics)]
        self._step_graph = StepGraph(steps, self.device, capture=cfg.sim.use_graph)
        if state is not None:
            self._restore_episode_state(state)  # undo the capture's warm-up step

    def _allocate_episodes(self) -> None:
        """Each env's episode (clip, motion time, speed, step, placement), the clip sampling
        weights, the reset mask and the start bins."""
        cfg, n, dev, lib = self.config, self.num_envs, self.device, self.motions
        self._clip = wp.zeros(n, dtype=wp.int32, device=dev)
        self._time = wp.zeros(n, dtype=float, device=dev)
        self._speed = wp.ones(n, dtype=float, device=dev)
        self._step = wp.zeros(n, dtype=wp.int32, device=dev)
        self._anchor = wp.zeros(n, dtype=wp.vec2, device=dev)
        self._origin = wp.zeros(n, dtype=wp.vec3, device=dev)
        self._counter = wp.zeros(1, dtype=wp.int32, device=dev)
        self._cumulative = wp.zeros(lib.num_clips, dtype=float, device=dev)
        self._duration: wp.array = wp.array(lib.durations, dtype=float, device=dev)
        # The envs a reset starts anew (+1: Newton's global world slot, always off).
        self._reset_mask = wp.zeros(n + 1, dtype=wp.bool, device=dev)
        self._previous_actions = wp.zeros((n, sk.NUM_DOFS), dtype=float, device=dev)
        self.start_bins = None
        if cfg.start_bins.enabled:
            self.start_bins = StartBins(cfg.start_bins, lib.durations, cfg.start_margin, n, dev)
            self._bin_offset, self._bin_cdf = self.start_bins.offset, self.start_bins.cdf
        else:  # the sampling kernel's bin inputs, unread
            self._bin_offset = wp.zeros(lib.num_clips + 1, dtype=wp.int32, device=dev)
            self._bin_cdf = wp.zeros(1, dtype=float, device=dev)
        self.set_clip_weights(lib.weights)

    def _allocate_outputs(self) -> None:
        """The observations, reward, flags and metrics a step writes, with their torch views."""
        n, dev = self.num_envs, self.device
        shapes = self.config.observation_shapes()
        self._obs_self = wp.zeros((n, *shapes["self"]), dtype=float, device=dev)
        self._obs_targets = wp.zeros((n, *shapes["targets"]), dtype=float, device=dev)
        self._obs_terrain = wp.zeros((n, *shapes["terrain"]), dtype=float, device=dev)
        self._reward = wp.zeros(n, dtype=float, device=dev)
        self._terms = wp.zeros((n, len(self.reward_terms)), dtype=float, device=dev)
        self._terminated = wp.zeros(n, dtype=wp.bool, device=dev)
        self._truncated = wp.zeros(n, dtype=wp.bool, device=dev)
        self._mpjpe_g = wp.zeros(n, dtype=float, device=dev)
        self._mpjpe_l = wp.zeros(n, dtype=float, device=dev)
        self._max_err = wp.zeros(n, dtype=float, device=dev)
        self._ref_body_speed = wp.zeros(n, dtype=float, device=dev)
        self._episode_length = wp.zeros(n, dtype=wp.int32, device=dev)
        t = wp.to_torch
        self.obs = {"self": t(self._obs_self), "targets": t(self._obs_targets), "terrain": t(self._obs_terrain)}
        self.reward = t(self._reward)
        self.terminated = t(self._terminated)
        self.truncated = t(self._truncated)
        self.info = {
            "mpjpe_g": t(self._mpjpe_g),  # m, mean over bodies of |sim - ref| (global)
            "mpjpe_l": t(self._mpjpe_l),  # m, the same relative to the roots
            "max_body_error": t(self._max_err),  # m, what termination tests
            "ref_body_speed": t(self._ref_body_speed),  # m/s, the reference's mean body speed now (router labels)
            "reward_terms": t(self._terms),  # (N, T): the terms of config.reward, named in self.reward_terms
            "episode_length": t(self._episode_length),  # steps of the episode that just ended (where done)
            "clip": t(self._clip),  # after the step (and any reset)
            "time": t(self._time),
            "step": t(self._step),  # control steps into the current episode
            "speed": t(self._speed),
        }

    # ------------------------------------------------------------------ public API
    def reset(
        self,
        clips: torch.Tensor | None = None,
        times: torch.Tensor | None = None,
        speeds: torch.Tensor | None = None,
        envs: torch.Tensor | None = None,
    ) -> dict[str, torch.Tensor]:
        """Reset every env, or the envs ``envs`` (indices; the others go on untouched): random
        episodes (clip by weight, start time, speed), or the given clips, start times (default 0)
        and speeds (default the fixed speed or 1), one of each per env reset."""
        ids = self._env_ids(envs)
        k = int(ids.numel())
        mask = wp.to_torch(self._reset_mask)
        mask.zero_()
        mask[ids] = True
        if clips is None:
            if times is not None or speeds is not None:
                raise ValueError("reset(times=..., speeds=...) needs clips=... too")
            self._reset_kernels(random_starts=True)
        else:
            dev = self.torch_device
            clips = torch.as_tensor(clips, device=dev).long()
            if clips.shape != (k,) or int(clips.min()) < 0 or int(clips.max()) >= self.motions.num_clips:
                raise ValueError(f"clips must be {k} clip indices in [0, {self.motions.num_clips})")
            fixed = self.config.fixed_speed or 1.0
            times = torch.zeros(k, device=dev) if times is None else torch.as_tensor(times, device=dev)
            speeds = torch.full((k,), fixed, device=dev) if speeds is None else torch.as_tensor(speeds, device=dev)
            if times.shape != (k,) or not torch.isfinite(times).all() or (times < 0).any():
                raise ValueError(f"times must be {k} finite start times >= 0 (s)")
            if speeds.shape != (k,) or not torch.isfinite(speeds).all() or (speeds <= 0).any():
                raise ValueError(f"speeds must be {k} positive playback speeds")
            wp.to_torch(self._clip)[ids] = clips.int()
            wp.to_torch(self._time)[ids] = times.float()
            wp.to_torch(self._speed)[ids] = speeds.float()
            wp.to_torch(self._step)[ids] = 0
            self._reset_kernels(random_starts=False)
        self._observe()
        return self.obs

    def _env_ids(self, envs) -> torch.Tensor:
        n = self.num_envs
        if envs is None:
            return torch.arange(n, device=self.torch_device)
        ids = torch.as_tensor(envs, device=self.torch_device).long().flatten()
        if ids.numel() == 0 or int(ids.min()) < 0 or int(ids.max()) >= n or ids.unique().numel() != ids.numel():
            raise ValueError(f"envs must be distinct env indices in [0, {n}), got {ids.tolist()[:16]}")
        return ids

    def step(self, actions: torch.Tensor):
        """Apply actions (N, 69) in [-1, 1]; returns obs, reward, terminated, truncated, info."""
        self._check_actions(actions)
        self.art.actions.copy_(actions)
        self._step_graph()
        return self.obs, self.reward, self.terminated, self.truncated, self.info

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Everything the next step depends on (physics, solver warm-start, episodes, RNG
        counter), as CPU tensors: restoring it continues a rollout exactly."""
        return {k: wp.to_torch(a).detach().cpu().clone() for k, a in self._persistent_arrays().items()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        arrays = self._persistent_arrays()
        # An env state saved before the action history was kept: the history starts at zero.
        missing = {"previous_actions"} - set(state)
        if set(state) | missing != set(arrays):
            raise ValueError(f"env state keys {sorted(state)} do not match {sorted(arrays)}")
        for k, a in arrays.items():
            view = wp.to_torch(a)
            if k in missing:
                view.zero_()
                continue
            if tuple(state[k].shape) != tuple(view.shape):
                raise ValueError(
                    f"env state {k}: shape {tuple(state[k].shape)}, this env has {tuple(view.shape)} "
                    "(a different number of envs?)"
                )
            view.copy_(state[k].to(view.device))
        if self.start_bins is not None:
            self.start_bins.after_load()
        self.reference.sample_now()
        self._observe()

    def set_clip_weights(self, weights) -> None:
        """Relative probabilities of drawing each clip at an episode start (the library's weights
        by default; training re-weights them toward the clips its evaluation fails)."""
        weights = np.asarray(weights, dtype=np.float64)
        if weights.shape != (self.motions.num_clips,):
            raise ValueError(f"clip weights must have shape ({self.motions.num_clips},), got {weights.shape}")
        if not np.all(np.isfinite(weights)) or weights.min() < 0 or weights.sum() <= 0:
            raise ValueError("motion sampling weights must be finite, >= 0 and not all zero")
        cumulative = np.cumsum(weights / weights.sum())
        cumulative[-1] = 1.0 + 1e-6  # u in [0, 1) always finds a clip
        # In place: a captured graph reads this memory.
        wp.to_torch(self._cumulative).copy_(torch.as_tensor(cumulative, dtype=torch.float32))
        if self.start_bins is not None:
            self.start_bins.set_clip_probabilities(weights / weights.sum())

    def update_start_bins(self) -> None:
        """Once per rollout: fold the bins' failure counts into the start distribution (no-op
        without ``config.start_bins.enabled``; device work only)."""
        if self.start_bins is not None:
            self.start_bins.update()

    @property
    def observation_shapes(self) -> dict[str, tuple[int, ...]]:
        return {k: tuple(v.shape[1:]) for k, v in self.obs.items()}

    def measure(self):
        """Reward, terminated/truncated flags and metrics of the current state against the reference
        at the envs' current times, without stepping or resetting anything."""
        self.reference.sample_now()
        self._score(self._measure_params)
        return self.reward, self.terminated, self.truncated, self.info

    def measure_and_observe(self):
        """:meth:`measure`, then the observations of the current state: every kernel a step runs
        after the physics, resets aside (benchmarks time them apart from the physics)."""
        self.measure()
        self._observe()
        return self.obs

    def step_reference(self):
        """A step without physics: motion time advances and every env's state is set exactly on
        its reference (an oracle for checking metrics and datasets). Returns what ``step`` does."""
        n, dev = self.num_envs, self.device
        wp.launch(ep.advance_time, dim=n, inputs=[self._speed, self.dt], outputs=[self._time, self._step], device=dev)
        self.set_state_to_reference()
        self._score(self._measure_params)
        return self.obs, self.reward, self.terminated, self.truncated, self.info

    def set_state_to_reference(self) -> None:
        """Put every env's simulated state exactly on its reference at the current time (and refresh obs)."""
        self._mask_all()
        self._reset_kernels(random_starts=False, height_offset=0.0, keep_origin=True)
        self._observe()

    # ------------------------------------------------------------------ the step
    # A step is the worlds' control step, then these launches, replayed as captured graphs.
    def _after_physics(self) -> None:
        n, dev = self.num_envs, self.device
        wp.launch(ep.advance_time, dim=n, inputs=[self._speed, self.dt], outputs=[self._time, self._step], device=dev)
        self.reference.sample_now()
        self._score(self._reward_params)
        if self.start_bins is not None:
            b = self.start_bins
            wp.launch(
                ep.count_bin_events,
                dim=n,
                inputs=[self.config.start_bins.seconds, b.offset, self._clip, self._time, self._step, self._terminated],
                outputs=[b.env_bin, b.entries, b.failures],
                device=dev,
            )
        wp.launch(  # the next step's previous actions (a kernel: captured with the step on cpu and cuda)
            ep.keep_actions,
            dim=(n, sk.NUM_DOFS),
            inputs=[self.art.arrays.actions],
            outputs=[self._previous_actions],
            device=dev,
        )
        self._reset_kernels(random_starts=True)
        self._observe()
        wp.launch(ep.increment, dim=1, outputs=[self._counter], device=dev)

    def _score(self, params: reward_kernels.RewardParams) -> None:
        wp.launch(
            self._reward_kernel,
            dim=self.num_envs,
            inputs=[params, self._tracking_state, self._time, self._duration, self._clip],
            outputs=[
                self._reward,
                self._terms,
                self._terminated,
                self._truncated,
                self._mpjpe_g,
                self._mpjpe_l,
                self._max_err,
                self._episode_length,
                self._reset_mask,
            ],
            device=self.device,
        )

    def _reset_kernels(
        self, random_starts: bool, height_offset: float | None = None, keep_origin: bool = False
    ) -> None:
        """Start new episodes in the envs whose reset mask is set (all launches, no host work):
        their reference state written into the worlds, once, and their action history cleared."""
        n, dev = self.num_envs, self.device
        if random_starts:
            wp.launch(
                ep.sample_episode_starts,
                dim=n,
                inputs=[
                    self._start_params,
                    self._counter,
                    self._reset_mask,
                    self._cumulative,
                    self._duration,
                    self._bin_offset,
                    self._bin_cdf,
                ],
                outputs=[self._clip, self._time, self._speed, self._step, self._anchor],
                device=dev,
            )
        ref, arrays = self.reference, self.art.arrays
        ref.sample_now(self._reset_mask, placed=False)  # the new episodes' first frames, in the clip's frame
        wp.launch(
            ep.write_reset_state,
            dim=n,
            inputs=[
                self._reset_mask,
                ref.now.pos,
                ref.now.quat,
                ref.now.lin_vel,
                ref.now.ang_vel,
                ref.joint_q,
                ref.joint_qd,
                self._anchor,
                self._origin_mode(keep_origin),
                self.terrain.grid,
                self.config.reset_height_offset if height_offset is None else height_offset,
                self.art.root_com,
                COORDS_PER_WORLD,
                DOFS_PER_WORLD,
            ],
            outputs=[self._origin, arrays.joint_q, arrays.joint_qd, self._previous_actions],
            device=dev,
        )
        ref.place_now(self._reset_mask)
        self.art.restart(self._reset_mask)

    def _origin_mode(self, keep: bool) -> int:
        if not self.terrain.rough:
            return int(ep.ORIGIN_ZERO)
        return int(ep.ORIGIN_KEEP if keep else ep.ORIGIN_FROM_ANCHOR)

    def _observe(self) -> None:
        """What the next step needs: the reference ahead (targets, and residual PD targets' base)
        and the observations of the current state."""
        n, dev, k = self.num_envs, self.device, self.config.future_frames
        self.reference.sample_ahead()
        body_q, lin, body_qd = self._sim_arrays()
        wp.launch(
            obs_kernels.self_observation,
            dim=(n, sk.NUM_BODIES),
            inputs=[body_q, lin, body_qd, self.terrain.grid],
            outputs=[self._obs_self],
            device=dev,
        )
        wp.launch(
            obs_kernels.target_observation,
            dim=(n, k, sk.NUM_BODIES),
            inputs=[body_q, self.targets.pos, self.targets.quat, self.targets.time, self.now.time, self._speed],
            outputs=[self._obs_targets],
            device=dev,
        )
        p = self.config.terrain.obs_points
        wp.launch(
            terrain_kernels.terrain_observation,
            dim=(n, p, p),
            inputs=[self.terrain.grid, body_q, sk.NUM_BODIES, p, self.config.terrain.obs_spacing],
            outputs=[self._obs_terrain],
            device=dev,
        )
        wp.launch(
            obs_kernels.reference_body_speed,
            dim=n,
            inputs=[self.now.lin_vel],
            outputs=[self._ref_body_speed],
            device=dev,
        )

    def _sim_arrays(self):
        a = self.art.arrays
        return a.body_q, a.body_lin_vel, a.body_qd

    # ------------------------------------------------------------------ helpers
    def _mask_all(self) -> None:
        """Select every env in the reset mask (Newton's global slot, the last, stays off)."""
        mask = wp.to_torch(self._reset_mask)
        mask.fill_(True)
        mask[self.num_envs] = False

    def _check_actions(self, actions: torch.Tensor) -> None:
        check_action_shape(actions, self.num_envs)
        if self.config.check_actions:
            bad = ~torch.isfinite(actions).all(dim=1)
            if self.defer_action_check:
                self.nonfinite_action_steps += bad.sum()
            elif bad.any():
                envs = bad.nonzero().flatten().tolist()
                raise ValueError(f"actions contain NaN or inf in envs [{listed(envs, 16)}]; nothing was simulated")

    def _make_tracking_state(self) -> reward_kernels.TrackingState:
        """What the reward terms read: the worlds' arrays and the reference now (stable arrays, so
        the captured step may hold the struct)."""
        a, now = self.art.arrays, self.now
        s = reward_kernels.TrackingState()
        n = self.num_envs
        fields = {
            "joint_q": a.joint_q.reshape((n, COORDS_PER_WORLD)),
            "joint_qd": a.joint_qd.reshape((n, DOFS_PER_WORLD)),
            "body_q": a.body_q,
            "body_lin_vel": a.body_lin_vel,
            "body_qd": a.body_qd,
            "ref_pos": now.pos,
            "ref_quat": now.quat,
            "ref_lin_vel": now.lin_vel,
            "ref_ang_vel": now.ang_vel,
            "ref_joint_q": self.reference.joint_q,
            "ref_joint_qd": self.reference.joint_qd,
            "actions": a.actions,
            "previous_actions": self._previous_actions,
            "power": a.power,
            "episode_step": self._step,
        }
        for name, array in fields.items():
            setattr(s, name, array)
        return s

    def _make_reward_params(self, auto_reset: bool) -> reward_kernels.RewardParams:
        cfg, dev = self.config, self.device
        terms = list(cfg.reward.terms().values())
        p = reward_kernels.RewardParams()
        p.term_weight = wp.array([t.weight for t in terms], dtype=float, device=dev)
        p.term_scale = wp.array([t.scale or 0.0 for t in terms], dtype=float, device=dev)
        p.term_shaped = wp.array([int(t.scale is not None) for t in terms], dtype=wp.int32, device=dev)
        p.term_free_steps = wp.array([t.free_steps for t in terms], dtype=wp.int32, device=dev)
        p.term_cap = wp.array([math.inf if t.cap is None else t.cap for t in terms], dtype=float, device=dev)
        p.termination_distance = cfg.termination_distance or 0.0
        p.grace_steps, p.max_episode_steps, p.auto_reset = cfg.grace_steps, cfg.max_episode_steps, int(auto_reset)
        return p

    def _make_start_params(self) -> ep.StartParams:
        cfg = self.config
        p = ep.StartParams()
        p.seed = cfg.seed
        p.start_at_zero_prob = cfg.start_at_zero_prob
        p.start_margin = cfg.start_margin
        p.speed_min, p.speed_max = cfg.speed_min, cfg.speed_max
        p.fixed_speed = cfg.fixed_speed or 0.0
        p.anchor_spread = max(self.terrain.half - 3.0, 0.0)
        p.bin_seconds = cfg.start_bins.seconds if cfg.start_bins.enabled else 0.0
        return p

    def _persistent_arrays(self) -> dict[str, wp.array]:
        arrays = {f"episode.{i}": a for i, a in enumerate(self._episode_arrays())}
        arrays["previous_actions"] = self._previous_actions  # the reward terms' action history
        arrays.update(self.art.persistent_arrays())
        return arrays

    def _episode_arrays(self) -> list[wp.array]:
        arrays = [self._clip, self._time, self._speed, self._step, self._anchor, self._origin, self._counter]
        if self.start_bins is not None:
            arrays += list(self.start_bins.arrays.values())
        return arrays

    def _save_episode_state(self) -> dict:
        arrays = self.art.arrays
        return {
            "episode": [wp.clone(a) for a in self._episode_arrays()],
            "joint_q": wp.clone(arrays.joint_q),
            "joint_qd": wp.clone(arrays.joint_qd),
        }

    def _restore_episode_state(self, state: dict) -> None:
        """Undo the warm-up steps taken while capturing the graph: the env is as reset() left it."""
        for dst, src in zip(self._episode_arrays(), state["episode"], strict=True):
            wp.copy(dst, src)
        if self.start_bins is not None:
            self.start_bins.after_load()
        wp.copy(self.art.arrays.joint_q, state["joint_q"])
        wp.copy(self.art.arrays.joint_qd, state["joint_qd"])
        self._mask_all()
        self.art.restart(self._reset_mask)
        self.reference.sample_now()
        self._observe()
