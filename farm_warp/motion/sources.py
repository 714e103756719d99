"""Where motions come from: ``--motions`` arguments resolved to one MotionLibrary.

A spec is a motion library file (``.npz`` written by ``farm_warp.data import``), a motion
file or a folder of them (imported on the fly) in any registered format (formats.py, which
``--help`` lists), mixed as they come; or ``embedded`` (the
retargeted DeepMimic clips, also the default when no spec is given). Each spec becomes one
dataset, named after the file or folder, for per-dataset evaluation. Retargeted clips are
cached per file (clip_cache.py), so a second load is fast.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from farm_warp.motion.clip import Clip, MotionFileError
from farm_warp.motion.formats import FORMATS, format_of, formats_help, read_with, suffixes
from farm_warp.motion.library import MotionLibrary
from farm_warp.threads import cpu_threads, one_torch_thread
from farm_warp.utils.progress import progress_bar

EMBEDDED = "embedded"


@dataclass
class ImportReport:
    imported: list[tuple[Path, Clip]] = field(default_factory=list)
    skipped: list[tuple[Path, str]] = field(default_factory=list)

    def lines(self) -> list[str]:
        out = [f"  ok    {p}  ({c.num_frames} frames, {c.duration:.2f} s)" for p, c in self.imported]
        out += [f"  SKIP  {p}: {why}" for p, why in self.skipped]
        return out


def find_motion_files(path: Path) -> list[Path]:
    """The motion files of a folder (recursively), of every registered format; a file as given."""
    if not path.is_dir():
        return [path]
    return sorted(p for p in path.rglob("*") if p.is_file() and format_of(p) is not None)


def load_motion_file(path: Path) -> Clip:
    """One motion file as a clip on our humanoid, by its format (retargeted ones through the cache)."""
    fmt = format_of(path)
    if fmt is not None:
        return fmt.read(path)
    of_suffix = [f.help for f in FORMATS.values() if path.suffix.lower() in f.suffixes]
    if of_suffix:  # the suffix is known, the content is not (a .txt without DeepMimic's JSON object)
        raise MotionFileError(path, f"not a {' or '.join(of_suffix)} file")
    raise MotionFileError(path, f"unsupported file type {path.suffix!r} (expected {', '.join(suffixes())})")


def import_motions(
    paths: list[Path], dataset: str | None = None, progress: bool = True, workers: int | None = None
) -> ImportReport:
    """Import motion files; a bad file is skipped and reported, never fatal. Files of formats
    whose reader is named by module (the built-in ones) are read by ``workers`` processes (default:
    the cores this process may use) where there are enough of them to pay for the processes'
    start; each file's clip is the same either way."""
    report = ImportReport()
    readers = [_named_reader(p) for p in paths]
    workers = min(workers or cpu_threads(), len(paths))
    parallel = workers > 1 and len(paths) >= PARALLEL_MIN_FILES and all(r is not None for r in readers)
    bar = progress_bar(total=len(paths), desc="importing", unit="file", disable=not progress)
    with contextlib.ExitStack() as stack:
        if parallel:
            pool = stack.enter_context(ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")))
            outcomes = pool.map(_read_one, readers, paths, chunksize=4)
        else:
            outcomes = map(_read_one, readers, paths)
        for p, (clip, problem) in zip(paths, outcomes, strict=True):
            bar.update()
            if clip is None:
                report.skipped.append((p, str(problem)))
                continue
            if dataset:
                clip.meta["dataset"] = dataset
            report.imported.append((p, clip))
    bar.close()
    # Names must be unique within a library: disambiguate same-named files from different folders.
    seen: dict[str, int] = {}
    for p, c in report.imported:
        if c.name in seen:
            c.name = f"{p.parent.name}/{c.name}"
        seen[c.name] = seen.get(c.name, 0) + 1
    return report


PARALLEL_MIN_FILES = 16  # fewer files do not pay for starting the reading processes (seconds each)


def _named_reader(path: Path) -> str | None:
    """The reader of the file's format where it is named by module, so that another process can
    import it; None for a reader passed as a function (read here, in this process)."""
    fmt = format_of(path)
    return fmt.reader if fmt is not None and isinstance(fmt.reader, str) else None


def _read_one(reader: str | None, path: Path) -> tuple[Clip | None, str | None]:
    """One file as (clip, None) or (None, why it was skipped); in a reading process or here."""
    try:
        with one_torch_thread():
            return (read_with(reader, path) if reader else load_motion_file(path)), None
    except MotionFileError as e:
        return None, e.problem


def load_spec(spec: str, device: str = "cpu", progress: bool = True) -> MotionLibrary:
    if spec == EMBEDDED:
        from farm_warp.motion.deepmimic import default_library

        return default_library(device=device, progress=progress)
    path = Path(spec)
    if not path.exists():
        raise MotionFileError(
            path,
            f"no such file or folder (use a motion library .npz, motion files or a folder of them: {formats_help()}; "
            f"or '{EMBEDDED}')",
        )
    if path.is_file() and MotionLibrary.is_library_file(path):
        return MotionLibrary.load(path, device=device)
    files = find_motion_files(path)
    if not files:
        raise MotionFileError(path, f"contains no motion files ({formats_help()})")
    report = import_motions(files, dataset=path.stem if path.is_file() else path.name, progress=progress)
    for p, why in report.skipped:
        print(f"warning: skipped {p}: {why}", file=sys.stderr)
    if not report.imported:
        raise MotionFileError(path, f"no usable clips ({len(report.skipped)} files skipped, see warnings above)")
    return MotionLibrary.from_clips([c for _, c in report.imported], device=device)


def load_motions(specs: list[str] | None, device: str = "cpu", progress: bool = True) -> MotionLibrary:
    """All specs in one library (``None`` or ``[]``: the embedded clips)."""
    libraries = [load_spec(s, device=device, progress=progress) for s in (specs or [EMBEDDED])]
    return combine(libraries, device)


def combine(libraries: list[MotionLibrary], device: str) -> MotionLibrary:
    """One library of several; a clip name seen in an earlier source is qualified by its dataset."""
    library = libraries[0] if len(libraries) == 1 else MotionLibrary.concat(libraries, device=device)
    seen: dict[str, str] = {}  # clip name -> its dataset
    for clip in library.clips:
        if seen.get(clip.name) == clip.dataset:  # the same source twice, or two sources of one name
            raise ValueError(
                f"clip {clip.name!r} comes twice from dataset {clip.dataset!r}: a motion source given "
                "twice? (sources of the same name: import one with --dataset)"
            )
        if clip.name in seen:
            clip.name = f"{clip.dataset}/{clip.name}"
        if clip.name in seen:
            raise ValueError(f"clip {clip.name!r} appears twice in the same dataset")
        seen[clip.name] = clip.dataset
    return library
