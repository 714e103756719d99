"""The humanoid worlds: Newton model, PD control, torch views, stepped by a registered engine
(MuJoCo Warp or MuJoCo's C engine, articulation/engine.py).

``SimConfig`` imports without Warp (configs are plain dataclasses); the worlds load on first use."""

from farm_warp.articulation.config import SimConfig

__all__ = ["HumanoidWorlds", "SimConfig", "resolve_device", "standing_height"]


def __getattr__(name: str):
    if name in ("HumanoidWorlds", "resolve_device", "standing_height"):
        from farm_warp.articulation import humanoid

        return getattr(humanoid, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
