"""Motion file formats: each one's reader, file suffixes and the words the command lines use for
it, registered in one place. ``--motions`` (train, evaluate, data) and ``data import`` read any
registered format; a new one is a reader (one file -> a Clip on our humanoid) and one
:func:`register_motion_format` line. This module loads no reader until a file is read, so that
``--help`` stays instant."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from farm_warp.registry import resolve

if TYPE_CHECKING:
    from farm_warp.motion.clip import Clip


@dataclass(frozen=True)
class MotionFormat:
    name: str
    suffixes: tuple[str, ...]  # lower case, with the dot
    reader: str | Callable[[Path], Clip]  # "module:function" or the function: one file -> a Clip
    help: str  # how the command lines name it, e.g. "AMASS .npz"
    accepts: str | Callable[[Path], bool] | None = None  # of the files with these suffixes, which are its own

    def read(self, path: Path) -> Clip:
        """The reader's clip; any error of the reader on this file is a MotionFileError naming it
        (a folder import then skips the file and says why, rather than stopping)."""
        return read_with(self.reader, path)

    def takes(self, path: Path) -> bool:
        return path.suffix.lower() in self.suffixes and (self.accepts is None or resolve(self.accepts)(path))


FORMATS: dict[str, MotionFormat] = {}


def read_with(reader: str | Callable[[Path], Clip], path: Path) -> Clip:
    """``reader``'s clip of ``path``. Any error of the reader on this file is a MotionFileError
    naming it (a folder import then skips the file and says why, rather than stopping)."""
    from farm_warp.motion.clip import MotionFileError

    function = resolve(reader)
    try:
        return function(path)
    except MotionFileError:
        raise
    except Exception as e:  # a user's reader may raise anything on a file it cannot read
        raise MotionFileError(path, f"cannot be read ({type(e).__name__}: {e})") from e


def register_motion_format(
    name: str,
    suffixes: tuple[str, ...],
    reader: str | Callable[[Path], Clip],
    help: str,
    accepts: str | Callable[[Path], bool] | None = None,
) -> None:
    FORMATS[name] = MotionFormat(name, tuple(s.lower() for s in suffixes), reader, help, accepts)


def unregister_motion_format(name: str) -> None:
    """Remove a format (a test's own registration, say); unknown names are an error."""
    if name not in FORMATS:
        raise KeyError(f"no motion format {name!r} is registered")
    del FORMATS[name]


def format_of(path: Path) -> MotionFormat | None:
    """The registered format that reads ``path`` (by its suffix and, where a format says, its content)."""
    return next((f for f in FORMATS.values() if f.takes(path)), None)


def suffixes() -> tuple[str, ...]:
    return tuple(dict.fromkeys(s for f in FORMATS.values() for s in f.suffixes))


def formats_help() -> str:
    """The formats as the command lines name them: "AMASS .npz, .bvh (...) or DeepMimic .txt"."""
    names = [f.help for f in FORMATS.values()]
    return ", ".join(names[:-1]) + f" or {names[-1]}" if len(names) > 1 else "".join(names)


def motion_sources() -> str:
    """Every motion source that --motions takes, for the command lines' help."""
    return f"a motion library .npz (data import), {formats_help()} files or folders of them, or 'embedded'"


register_motion_format("amass", (".npz",), "farm_warp.motion.amass:load_amass", "AMASS .npz")
register_motion_format(
    "bvh",
    (".bvh",),
    "farm_warp.motion.bvh_retarget:read_file",
    ".bvh (CMU CC_Base and cgspeed, Bandai Namco, LAFAN1 / Mixamo rigs)",
)
register_motion_format(
    "deepmimic",
    (".txt",),
    "farm_warp.motion.deepmimic:read_file",
    "DeepMimic .txt",
    accepts="farm_warp.motion.deepmimic:is_clip_file",
)
