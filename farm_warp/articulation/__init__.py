"""The humanoid worlds: Newton model, MuJoCo Warp solver, PD control, torch views."""

from farm_warp.articulation.config import SimConfig
from farm_warp.articulation.humanoid import HumanoidWorlds, resolve_device, standing_height

__all__ = ["HumanoidWorlds", "SimConfig", "resolve_device", "standing_height"]
