"""farm_warp: FARM humanoid motion tracking on NVIDIA Warp, Newton and MuJoCo Warp."""

import os as _os
import sys as _sys
import types as _types

# OpenMP's idle threads sleep instead of spinning (read when torch loads its OpenMP, so set before
# any import of torch): on a shared CPU, spinning threads cost training two thirds of its speed
# beside one busy process (farm_warp/threads.py). The environment's own setting wins.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

_wp: _types.ModuleType | None
try:
    import warp as _wp
except ModuleNotFoundError:  # the configs, the policy and PPO run without it (benchmarks/bench_update.py)
    _wp = None
if _wp is not None:
    # Nothing here differentiates through Warp (torch trains the policy): skipping adjoint
    # code generation makes the first compile of the MuJoCo Warp stack ~40% faster.
    _wp.config.enable_backward = False

__version__ = "0.1.0"


def _cuda_driver_present() -> bool:
    import ctypes

    for name in ("libcuda.so", "libcuda.so.1"):
        try:
            ctypes.CDLL(name)
            return True
        except OSError:
            pass
    return False


def quiet_warp() -> None:
    """Silence Warp's start-up banner and per-module load lines (warnings still print).

    On a machine without an NVIDIA driver, Warp's native start-up prints a CUDA warning on every
    command (into tables and logs too); there it only means "CPU only", so Warp is initialised
    here with that one line swallowed. With a driver, Warp says what it says."""
    if _wp is None:
        raise ModuleNotFoundError("farm_warp's simulation needs Warp: pip install warp-lang (see the README)")
    _wp.config.log_level = _wp.LOG_WARNING
    if not _sys.platform.startswith("linux") or _cuda_driver_present():
        return
    _sys.stderr.flush()
    saved, devnull = _os.dup(2), _os.open(_os.devnull, _os.O_WRONLY)
    try:
        _os.dup2(devnull, 2)
        _wp.init()
    finally:
        _os.dup2(saved, 2)
        _os.close(saved)
        _os.close(devnull)
