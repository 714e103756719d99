"""The humanoid worlds: Newton model, MuJoCo Warp solver, PD control, torch views.

``SimConfig`` imports without Warp (configs are plain dataclasses); the worlds load on first use."""

from farm_warp.articulation.config import SimConfig

__all__ = ["HumanoidWorlds", "SimConfig", "resolve_device", "standing_height"]


def __getattr__(name: str):
    if name in ("HumanoidWorlds", "resolve_device", "standing_height"):
        from farm_warp.articulation import humanoid

        return getattr(humanoid, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
