"""The reference an env tracks, sampled from the motion library on the device.

``ReferenceSampler`` fills K body frames per env; ``Reference`` is the one owner of everything
the tracking env reads of the reference: "now" (body frames and hinge angles at each env's
time), the K future target frames, and, for residual PD targets, the hinge angles one step
ahead, written into the worlds' PD input."""

from __future__ import annotations

import warp as wp

from farm_warp import skeleton as sk
from farm_warp.kernels import motion as motion_kernels
from farm_warp.kernels import terrain as terrain_kernels
from farm_warp.motion.library import MotionLibrary


class ReferenceSampler:
    """Samples K reference frames per env at offsets first_offset..first_offset+K-1 (in units of dt * v).

    Outputs are Warp arrays (``pos``, ``quat``, ``lin_vel``, ``ang_vel``: (N, K, 24); ``time``:
    (N, K)) with torch views in ``self.torch``; the env's kernels read them directly."""

    def __init__(
        self, library: MotionLibrary, num_envs: int, num_frames: int, first_offset: int = 0, dt: float = 1.0 / 30.0
    ):
        self.library = library
        self.num_envs, self.num_frames, self.first_offset, self.dt = num_envs, num_frames, first_offset, dt
        dev = wp.get_device(library.device)
        shape = (num_envs, num_frames, sk.NUM_BODIES)
        self.pos = wp.zeros(shape, dtype=wp.vec3, device=dev)
        self.quat = wp.zeros(shape, dtype=wp.quat, device=dev)
        self.lin_vel = wp.zeros(shape, dtype=wp.vec3, device=dev)
        self.ang_vel = wp.zeros(shape, dtype=wp.vec3, device=dev)
        self.time = wp.zeros((num_envs, num_frames), dtype=float, device=dev)
        self.all = wp.full(num_envs, True, dtype=wp.bool, device=dev)
        self.torch = {name: wp.to_torch(getattr(self, name)) for name in ("pos", "quat", "lin_vel", "ang_vel", "time")}

    def sample(self, env_clip: wp.array, env_time: wp.array, env_speed: wp.array, mask: wp.array | None = None) -> None:
        """The frames of the envs in ``mask`` (default: every env); the others keep theirs."""
        lib = self.library.wp
        wp.launch(
            motion_kernels.sample_reference,
            dim=(self.num_envs, self.num_frames, sk.NUM_BODIES),
            inputs=[
                lib["clip_start"],
                lib["clip_frames"],
                lib["clip_fps"],
                lib["body_pos"],
                lib["body_quat"],
                lib["body_lin_vel"],
                lib["body_ang_vel"],
                env_clip,
                env_time,
                env_speed,
                self.all if mask is None else mask,
                self.first_offset,
                self.dt,
            ],
            outputs=[self.pos, self.quat, self.lin_vel, self.ang_vel, self.time],
            device=self.pos.device,
        )


class Reference:
    """What a tracking env reads of its reference, sampled by one owner from the envs' episodes
    (clip, time, speed arrays). Positions are in the world: on rough terrain each env's frames
    are moved by its episode origin onto the ground (``origin``, ``grid``)."""

    def __init__(
        self,
        library: MotionLibrary,
        episodes: tuple[wp.array, wp.array, wp.array],
        future_frames: int,
        dt: float,
        origin: wp.array,
        grid: terrain_kernels.HeightGrid | None = None,
        pd_reference: tuple[wp.array, wp.array] | None = None,
    ):
        """``pd_reference``: the worlds' (q, qd) PD input, which :meth:`sample_ahead` fills with
        the hinge angles and velocities one step ahead (residual PD targets)."""
        self.library = library
        self.episodes = episodes
        self.dt = dt
        self.origin, self.grid = origin, grid
        self.pd_reference = pd_reference
        n = int(episodes[0].shape[0])
        self.num_envs = n
        dev = wp.get_device(library.device)
        self.now = ReferenceSampler(library, n, 1, first_offset=0, dt=dt)  # the reward's, and a reset's state
        self.targets = ReferenceSampler(library, n, future_frames, first_offset=1, dt=dt)  # the observations'
        self.joint_q = wp.zeros((n, sk.NUM_DOFS), dtype=float, device=dev)  # hinges now
        self.joint_qd = wp.zeros((n, sk.NUM_DOFS), dtype=float, device=dev)
        self.torch = {"joint_q": wp.to_torch(self.joint_q), "joint_qd": wp.to_torch(self.joint_qd)}

    def sample_now(self, mask: wp.array | None = None, placed: bool = True) -> None:
        """Body frames and hinge angles at each env's time, for the envs in ``mask`` (default:
        all). ``placed`` False leaves them in the clip's frame (a reset places them once the
        episode's origin is chosen: :meth:`place_now`)."""
        self.now.sample(*self.episodes, mask)
        self._sample_joints(0.0, self.joint_q, self.joint_qd, mask)
        if placed:
            self.place_now(mask)

    def place_now(self, mask: wp.array | None = None) -> None:
        """Move the "now" frames of the envs in ``mask`` by their origins onto the terrain."""
        self._place(self.now, mask)

    def sample_ahead(self) -> None:
        """What the next step needs: the K target frames and, for residual PD targets, the hinges
        one step ahead (the worlds' PD input)."""
        self.targets.sample(*self.episodes)
        self._place(self.targets, None)
        if self.pd_reference is not None:
            self._sample_joints(self.dt, *self.pd_reference, None)

    def _place(self, frames: ReferenceSampler, mask: wp.array | None) -> None:
        if self.grid is None:  # flat ground: the clip's frame is the world's
            return
        wp.launch(
            terrain_kernels.offset_reference,
            dim=(self.num_envs, frames.num_frames),
            inputs=[self.grid, self.origin, frames.all if mask is None else mask],
            outputs=[frames.pos],
            device=frames.pos.device,
        )

    def _sample_joints(self, lead: float, q: wp.array, qd: wp.array, mask: wp.array | None) -> None:
        """Hinge angles and velocities at t + lead v into ``q`` / ``qd``."""
        lib = self.library.wp
        wp.launch(
            motion_kernels.sample_joints,
            dim=(self.num_envs, sk.NUM_DOFS),
            inputs=[
                lib["clip_start"],
                lib["clip_frames"],
                lib["clip_fps"],
                lib["joint_q"],
                lib["joint_qd"],
                *self.episodes,
                self.now.all if mask is None else mask,
                lead,
            ],
            outputs=[q, qd],
            device=q.device,
        )
