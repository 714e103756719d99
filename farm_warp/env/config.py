"""Configuration of the tracking environment (MaskedMimic's FC tracker, as FARM uses it)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

from farm_warp.articulation.config import SimConfig
from farm_warp.env.reward_terms import REWARD_TERMS, Term, term  # noqa: F401 (Term, term: the table's API)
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


class RewardConfig:
    """The reward's table: r = sum over its terms, in the registry's order (env/reward_terms.py;
    the logged ``reward/<name>`` and the columns of ``info["reward_terms"]`` follow it). Every
    registered term is in it, at its registered default unless given; ``cfg.pos`` reads a term and
    ``--set env.reward.pos.weight=0.6`` changes one. A saved table (a checkpoint's config) that
    lacks a term registered since loads it at weight 0 (``missing``): a checkpoint keeps the reward
    it was trained with."""

    _terms: dict[str, Term]
    missing: tuple[str, ...]

    def __init__(self, **terms: Term):
        unknown = sorted(set(terms) - set(REWARD_TERMS))
        if unknown:
            raise ValueError(f"RewardConfig: unknown terms {unknown} (registered: {', '.join(REWARD_TERMS)})")
        table = {n: terms[n] if n in terms else dataclasses.replace(e.default) for n, e in REWARD_TERMS.items()}
        object.__setattr__(self, "_terms", table)
        object.__setattr__(self, "missing", ())  # the terms a saved table lacked, loaded at weight 0

    def __getattr__(self, name: str) -> Term:
        terms = self.__dict__.get("_terms", {})
        if name in terms:
            return terms[name]
        raise AttributeError(f"RewardConfig has no term {name!r} (it has: {', '.join(terms)})")

    def __setattr__(self, name: str, value: Term) -> None:
        if name not in self._terms or not isinstance(value, Term):
            raise AttributeError(f"RewardConfig.{name}: set a registered term to a Term")
        self._terms[name] = value

    def __eq__(self, other: object) -> bool:
        return isinstance(other, RewardConfig) and self._terms == other._terms

    def __repr__(self) -> str:
        return f"RewardConfig({', '.join(f'{k}={v}' for k, v in self._terms.items())})"

    def __deepcopy__(self, memo: dict) -> RewardConfig:
        return self.with_terms()

    def with_terms(self, **terms: Term) -> RewardConfig:
        """A copy with ``terms`` changed."""
        out = RewardConfig(**{**{k: dataclasses.replace(v) for k, v in self._terms.items()}, **terms})
        object.__setattr__(out, "missing", self.missing)
        return out

    def terms(self) -> dict[str, Term]:
        """The terms by name, in the table's order."""
        return dict(self._terms)

    # The config codec (utils/configs.py): the same shape as a dataclass of Term fields.
    def config_children(self) -> dict[str, tuple[object, type]]:
        return {k: (v, Term) for k, v in self._terms.items()}

    def to_config_dict(self) -> dict:
        return {k: dataclasses.asdict(v) for k, v in self._terms.items()}

    @classmethod
    def from_config_dict(cls, data: dict, where: str = "reward") -> RewardConfig:
        if not isinstance(data, dict):
            raise ValueError(f"{where}: expected a mapping, got {type(data).__name__}")
        unknown = sorted(set(data) - set(REWARD_TERMS))
        if unknown:
            raise ValueError(
                f"{where}: unknown reward terms {unknown} (registered: {', '.join(REWARD_TERMS)}; a term "
                "from a plugin needs the plugin loaded, FARM_WARP_PLUGINS)"
            )
        terms = {}
        for k, v in data.items():
            if not isinstance(v, dict) or not set(v) <= {f.name for f in dataclasses.fields(Term)}:
                raise ValueError(f"{where}.{k}: expected a term's weight, scale, free_steps and cap, got {v!r}")
            terms[k] = Term(**v)
        missing = tuple(n for n in REWARD_TERMS if n not in data)
        for n in missing:  # a term registered after this table was saved: it did not count then
            terms[n] = dataclasses.replace(REWARD_TERMS[n].default, weight=0.0)
        out = cls(**terms)
        object.__setattr__(out, "missing", missing)
        return out

    def validate(self) -> None:
        for name, t in self._terms.items():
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
