"""Argument types shared by the command lines: a bad value exits with code 2 and a message
naming the flag (argparse adds "argument --flag:" to the text raised here)."""

from __future__ import annotations

import argparse
import math
import sys


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error (and a pointer to --help) instead of the usage block."""

    def error(self, message: str):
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


def fraction(text: str) -> float:
    value = positive_float(text)
    if value > 1:
        raise argparse.ArgumentTypeError(f"must lie in (0, 1], got {text}")
    return value


PHYSICS_CHOICES = ("auto", "mujoco_warp", "mujoco_c")  # articulation/config.py's PHYSICS, without its imports


def add_physics_flag(p: argparse.ArgumentParser, default: str) -> None:
    """--physics: the engine that steps the worlds (``default`` says what applies without it)."""
    p.add_argument(
        "--physics",
        choices=PHYSICS_CHOICES,
        help="the engine that steps the simulation: mujoco_warp (MuJoCo Warp, cuda or cpu), mujoco_c "
        "(MuJoCo's C engine, cpu only, many times faster there), auto (mujoco_warp on cuda, mujoco_c "
        f"on cpu) (default: {default})",
    )
