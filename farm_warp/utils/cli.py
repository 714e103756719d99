"""Argument types shared by the command lines: a bad value exits with code 2 and a message
naming the flag (argparse adds "argument --flag:" to the text raised here)."""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Callable
from typing import Any

from farm_warp.utils.names import closest, did_you_mean, near_paths


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error (and a pointer to --help) instead of the usage block, and
    no abbreviated flags: a typo such as --num-env is an error, not silently --num-envs."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        # argparse's "invalid choice: 'smal' (choose from ...)": name the closest choices too
        bad = re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)", message)
        if bad:
            choices = [c.strip().strip("'") for c in bad.group(2).split(",")]
            message += did_you_mean(closest(bad.group(1), choices))
        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


def _whole_number(text: str, minimum: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {value}")
    return value


def positive_int(text: str) -> int:
    return _whole_number(text, 1)


def non_negative_int(text: str) -> int:
    return _whole_number(text, 0)


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def open_fraction(text: str) -> float:
    value = positive_float(text)
    if value >= 1:
        raise argparse.ArgumentTypeError(f"must lie in (0, 1), got {text}")
    return value


MAX_PLAYBACK_SPEED = 3.0  # twice FARM's fastest training speed (1.5x); faster, a clip lasts a few policy steps


def playback_speed(text: str) -> float:
    value = positive_float(text)
    if value > MAX_PLAYBACK_SPEED:
        raise argparse.ArgumentTypeError(f"must lie in (0, {MAX_PLAYBACK_SPEED:g}], got {text}")
    return value


def fraction(text: str) -> float:
    value = positive_float(text)
    if value > 1:
        raise argparse.ArgumentTypeError(f"must lie in (0, 1], got {text}")
    return value


def physics_flag_options(default: str) -> dict:
    """argparse's arguments of --physics: the registered engines (``default`` says what applies
    without the flag)."""
    from farm_warp.articulation.config import AUTO_ENGINES, ENGINES, physics_names  # a plain module: no Warp

    engines = ", ".join(f"{name} ({entry.help})" for name, entry in ENGINES.items())
    auto = ", ".join(f"{engine} on {device}" for device, engine in AUTO_ENGINES.items())
    return {
        "choices": physics_names(),
        "help": f"the engine that steps the simulation: {engines}, or auto ({auto}) (default: {default})",
    }


def add_physics_flag(p: argparse.ArgumentParser, default: str) -> None:
    p.add_argument("--physics", **physics_flag_options(default))


def command_main(
    argv: list[str] | None,
    parse: Callable[[list[str] | None], Any],
    early: Callable[[Any], dict],
    body: Callable[[Any], int],
    errors: tuple[type[BaseException], ...] = (ValueError,),
) -> int:
    """Every command's main: the user's plugins, then ``parse(argv)``, the early checks of
    ``early(args)`` (``refused_early``'s arguments), Warp's start-up quieted, and ``body(args)``.
    A bad input (``errors``: ValueError, which MotionFileError and CheckpointError are) is one
    line, ``error: ...``, and exit code 2."""
    if plugins_refused():
        return 2
    args = parse(argv)
    if refused_early(**early(args)):
        return 2
    from farm_warp import quiet_warp

    quiet_warp()
    try:
        return body(args)
    except errors as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader went away (`| head`): stop quietly, as a Unix tool does
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit's flush
        return 1
    except KeyboardInterrupt:
        print("\ninterrupted (Ctrl-C)", file=sys.stderr)
        return 130


def plugins_refused() -> bool:
    """Load the user's plugins (farm_warp/registry.py: FARM_WARP_PLUGINS and entry points) before a
    command builds its parser; whether one failed, said in one line. The caller then exits with 2."""
    from farm_warp.registry import load_plugins

    try:
        load_plugins()
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return True
    return False


def refused_early(
    checkpoints: dict[str, list[str] | str | None] | None = None,
    motions: list[str] | None = None,
    files: dict[str, str | None] | None = None,
    device: str | None = None,
) -> bool:
    """Whether the command line's paths or device are wrong, said in one line ("error: ...")
    before the heavy imports (Warp's start-up, Newton, MuJoCo Warp): a missing checkpoint, motion
    source or file, a malformed device. The full checks still run later; this only makes the
    common mistakes cost no wait. The caller then exits with 2."""
    problem = _early_problem(checkpoints, motions, files, device)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
    return problem is not None


def _early_problem(checkpoints, motions, files, device) -> str | None:
    from pathlib import Path

    for flag, paths in (checkpoints or {}).items():
        for path in [paths] if isinstance(paths, str) else paths or []:
            if not Path(path).exists():
                return f"{path}: no such checkpoint ({flag}){did_you_mean(near_paths(path))}"
    for spec in motions or []:
        if spec != "embedded" and not Path(spec).exists():
            near = did_you_mean(near_paths(spec) or closest(spec, ["embedded"]))
            return f"{spec}: no such file or folder{near} (motion files, folders of them, a library .npz or 'embedded')"
    for flag, path in (files or {}).items():
        if path is not None and not Path(path).exists():
            return f"{flag} {path}: no such file{did_you_mean(near_paths(path))}"
    if device is not None:
        from farm_warp.articulation.config import device_name_problem  # a plain dataclass module: no Warp

        problem = device_name_problem(device)
        if problem is None and device.startswith("cuda") and cuda_device_count() == 0:
            return (
                f"device {device!r} requested but this machine has no CUDA device (no NVIDIA driver answers); use 'cpu'"
            )
        return problem
    return None


def cuda_device_count() -> int:
    """CUDA devices the NVIDIA driver reports, asked directly (milliseconds; Warp's start-up takes
    seconds): 0 where no driver library loads or it finds none."""
    import ctypes
    import sys

    name = "nvcuda.dll" if sys.platform == "win32" else "libcuda.so.1"
    try:
        driver = ctypes.CDLL(name)
        count = ctypes.c_int(0)
        if driver.cuInit(0) != 0 or driver.cuDeviceGetCount(ctypes.byref(count)) != 0:
            return 0
        return count.value
    except (OSError, AttributeError):
        return 0
