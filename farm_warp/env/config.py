"""Configuration of the tracking environment (MaskedMimic's FC tracker, as FARM uses it)."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Literal

from farm_warp.articulation.config import SimConfig
from farm_warp.kernels.layout import SELF_DIM, TARGET_DIM

# FARM's frame-accelerated augmentation: each episode at v ~ U[1, 1.5]; the base stage plays v = 1.
FARM_SPEEDS = (1.0, 1.5)


TerrainKind = Literal["flat", "rough"]


@dataclass
class TerrainConfig:
    kind: TerrainKind = "flat"
    size: float = 20.0  # m, side of the square height field (rough)
    resolution: float = 0.1  # m between height samples
    bump_height: float = 0.04  # m, amplitude of the smooth random bumps
    bump_length: float = 0.6  # m, spacing of the bumps' control points
    ramp_height: float = 0.15  # m, height of the ramps (slopes)
    ramp_count: int = 12
    seed: int = 0
    # Observation: points_per_side^2 heights around the root, heading-aligned. 16 points
    # 0.1 m apart span +-0.75 m; obs_spacing = 2/15 spans +-1 m.
    obs_points: int = 16
    obs_spacing: float = 0.1

    def validate(self) -> None:
        if self.kind not in ("flat", "rough"):
            raise ValueError(f"TerrainConfig.kind must be 'flat' or 'rough', got {self.kind!r}")
        if self.obs_points < 1 or self.obs_spacing <= 0:
            raise ValueError("TerrainConfig.obs_points must be >= 1 and obs_spacing > 0")
        if self.kind == "rough" and (self.size < 8.0 or self.resolution <= 0):
            raise ValueError("rough terrain needs size >= 8 m and resolution > 0")


@dataclass
class Term:
    """One reward term, measured by the Warp function registered under its name in the table
    (kernels/rewards.py, ``@reward_term``): ``weight * exp(-scale * e)`` of its error e, or with no
    scale the penalty ``-weight * min(e, cap)``. Zero for an episode's first ``free_steps`` steps."""

    weight: float
    scale: float | None = None
    free_steps: int = 0
    # A penalty's bound per env and step (None: unbounded). A few envs whose physics blows up can
    # otherwise outweigh every other env's reward in the batch (docs/recipe.md, "PD control").
    cap: float | None = None


def term(weight: float, scale: float | None = None, free_steps: int = 0, cap: float | None = None):
    """A RewardConfig field holding ``Term(weight, scale, free_steps, cap)``."""
    return field(default_factory=lambda: Term(weight, scale, free_steps, cap))


@dataclass
class RewardConfig:
    """The reward's table: r = sum over its terms, in this order (the logged ``reward/<name>``
    and the columns of ``info["reward_terms"]`` follow it). A term is a field of type Term here
    and a function of the same name in kernels/rewards.py (docs/extending.md)."""

    pos: Term = term(0.5, 100.0)  # body positions, mean squared error, m^2
    rot: Term = term(0.3, 10.0)  # body rotation angles, rad^2
    vel: Term = term(0.1, 0.5)  # body linear velocities, (m/s)^2
    ang_vel: Term = term(0.1, 0.1)  # body angular velocities, (rad/s)^2
    root_height: Term = term(0.2, 100.0)  # the root's height, m^2
    # PD power sum |tau qd|, W: off while PD settles after a reset; at most 0.2 a step (20 kW,
    # beyond which the corpus holds only physics blow-ups: docs/results.md)
    power: Term = term(1e-5, free_steps=5, cap=2e4)

    def terms(self) -> dict[str, Term]:
        """The terms by name, in the table's order."""
        return {f.name: getattr(self, f.name) for f in fields(self) if isinstance(getattr(self, f.name), Term)}

    def validate(self) -> None:
        for name, t in self.terms().items():
            if t.weight < 0 or (t.scale is not None and t.scale < 0) or t.free_steps < 0:
                raise ValueError(
                    f"RewardConfig.{name}: weight, scale and free_steps must be >= 0 "
                    f"(a penalty is a term without a scale), got {t}"
                )
            if t.cap is not None and (t.scale is not None or not t.cap > 0):
                raise ValueError(
                    f"RewardConfig.{name}: cap bounds a penalty (a term without a scale) and must be > 0, got {t}"
                )


@dataclass
class StartBinsConfig:
    """Failure-weighted start times within clips (env/start_bins.py); off: uniform start times."""

    enabled: bool = False
    seconds: float = 1.0  # bin length, in seconds of the clip
    uniform_floor: float = 0.1  # share of a clip's random starts spread uniformly over its bins
    ema: float = 0.1  # weight of one rollout's counts in each bin's moving averages of entries and failures
    lookback: float = 0.5  # a bin also draws this share of the next bin's failure rate

    def validate(self) -> None:
        if not self.seconds > 0:
            raise ValueError(f"StartBinsConfig.seconds must be positive, got {self.seconds}")
        if not 0 <= self.uniform_floor <= 1:
            raise ValueError(f"StartBinsConfig.uniform_floor must lie in [0, 1], got {self.uniform_floor}")
        if not 0 < self.ema <= 1:
            raise ValueError(f"StartBinsConfig.ema must lie in (0, 1], got {self.ema}")
        if self.lookback < 0:
            raise ValueError(f"StartBinsConfig.lookback must be >= 0, got {self.lookback}")


@dataclass
class EnvConfig:
    num_envs: int = 16
    sim: SimConfig = field(default_factory=SimConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    future_frames: int = 15  # K target frames at t + k dt v, k = 1..K
    # PD targets: False, q* = scale * a (absolute, MaskedMimic / ProtoMotions); True, residual
    # around the reference: q* = q_ref(t + dt v) + (kd / kp) qd_ref + scale * a, so a = 0
    # replays the clip with velocity tracking and the policy learns the corrections (DReCon).
    residual_actions: bool = False
    # Frame-accelerated augmentation: v ~ U[speed_min, speed_max] per episode; fixed_speed overrides.
    speed_min: float = FARM_SPEEDS[0]
    speed_max: float = FARM_SPEEDS[1]
    fixed_speed: float | None = None
    termination_distance: float | None = 0.25  # m, any body this far from its reference; None: never
    grace_steps: int = 5  # no termination in the first steps after a reset
    max_episode_steps: int = 1000
    start_at_zero_prob: float = 0.2  # otherwise a uniform start time
    start_margin: float = 0.5  # s: random starts leave at least this much of the clip
    start_bins: StartBinsConfig = field(default_factory=StartBinsConfig)  # where in a clip random starts fall
    reset_height_offset: float = 0.01  # m added to the reference root height at a reset
    auto_reset: bool = True  # done envs restart at once (evaluation turns this off)
    check_actions: bool = True  # raise on NaN / inf actions (a device sync per step, or deferred: TrackingEnv)
    seed: int = 0

    def observation_shapes(self) -> dict[str, tuple[int, ...]]:
        """Per-env observation shapes (kernels/layout.py): what the env allocates and the policy reads."""
        return {
            "self": (SELF_DIM,),
            "targets": (self.future_frames, TARGET_DIM),
            "terrain": (self.terrain.obs_points**2,),
        }

    def validate(self) -> None:
        self.sim.validate()
        self.reward.validate()
        self.terrain.validate()
        self.start_bins.validate()
        if self.num_envs < 1:
            raise ValueError(f"EnvConfig.num_envs must be >= 1, got {self.num_envs}")
        if self.future_frames < 1:
            raise ValueError(f"EnvConfig.future_frames must be >= 1, got {self.future_frames}")
        if not 0 < self.speed_min <= self.speed_max:
            raise ValueError(f"need 0 < speed_min <= speed_max, got {self.speed_min}, {self.speed_max}")
        if self.fixed_speed is not None and self.fixed_speed <= 0:
            raise ValueError(f"EnvConfig.fixed_speed must be positive, got {self.fixed_speed}")
        if self.termination_distance is not None and self.termination_distance <= 0:
            raise ValueError("EnvConfig.termination_distance must be positive (or None to disable)")
        if not 0 <= self.start_at_zero_prob <= 1:
            raise ValueError("EnvConfig.start_at_zero_prob must lie in [0, 1]")
