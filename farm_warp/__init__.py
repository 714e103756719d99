"""farm_warp: FARM humanoid motion tracking on NVIDIA Warp, Newton and MuJoCo Warp."""

import warp as _wp

# Nothing here differentiates through Warp (torch trains the policy): skipping adjoint
# code generation makes the first compile of the MuJoCo Warp stack ~40% faster.
_wp.config.enable_backward = False

__version__ = "0.1.0"


def quiet_warp() -> None:
    """Silence Warp's start-up banner and per-module load lines (warnings still print)."""
    _wp.config.log_level = _wp.LOG_WARNING
