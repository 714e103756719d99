"""Per-dataset summaries, FARM-style markdown tables, comparisons, per-clip CSVs.

Success is the paper's: the share of clips whose global MPJPE never exceeds 0.5 m. Falls
(pelvis on the ground while the reference's is not) are counted in their own column.
MPJPE_g, MPJPE_l, velocity and acceleration errors are means over the successful clips, as
in PHC and FARM (a failed clip's error after losing track says little); they are also given
over all clips ("*_all"), labelled, so that a run where nothing succeeds still says something.
Where no value exists (no successful clip) the JSON holds null, the tables "-".
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from farm_warp.evaluation.metrics import relative_change
from farm_warp.evaluation.rollout import ClipResult
from farm_warp.motion.stats import BANDS
from farm_warp.utils.io import atomic_path

METRICS = ("mpjpe_g", "mpjpe_l", "vel_error", "acc_error")
TOTAL = "Total"


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else float("nan")


def summarize_group(results: list[ClipResult]) -> dict:
    ok = [r for r in results if r.success]
    out: dict[str, float | list[float]] = {
        "clips": len(results),
        "success_rate": 100.0 * len(ok) / max(len(results), 1),
        "failures": len(results) - len(ok),
        "falls": sum(r.fell for r in results),
        "mean_joint_speed": _mean([r.mean_joint_speed for r in results]),
    }
    for m in METRICS:
        out[m] = _mean([getattr(r, m) for r in ok])
        out[f"{m}_all"] = _mean([getattr(r, m) for r in results])
    shares = [(r.route_share, r.frames) for r in results if r.route_share is not None]
    if shares:
        frames = np.array([f for _, f in shares], dtype=float)
        matrix = np.array([s for s, _ in shares])
        share = (matrix * frames[:, None]).sum(0) / max(frames.sum(), 1.0)
        out["route_share"] = [float(x) for x in share]
    return out


def summarize(
    results: list[ClipResult], split_of: dict[str, str] | None = None, band_of: dict[str, str] | None = None
) -> dict[str, dict]:
    """{dataset: summary, ..., "Total": summary over every clip}. With ``split_of`` (clip name ->
    "train" / "validation"), each dataset's clips of each split and each split's total apart. With
    ``band_of`` (clip name -> "low-dynamic" / "high-dynamic"), each band's total too, within each
    split where there is one ("Total validation high-dynamic")."""
    split = (lambda r: split_of.get(r.name, "unlisted")) if split_of else (lambda r: "")  # noqa: E731
    if not split_of:
        datasets = list(dict.fromkeys(r.dataset for r in results))
        out = {d: summarize_group([r for r in results if r.dataset == d]) for d in datasets}
    else:
        group = lambda r: f"{r.dataset} {split(r)}"  # noqa: E731
        keys = list(dict.fromkeys(group(r) for r in results))
        out = {k: summarize_group([r for r in results if group(r) == k]) for k in keys}
        for label in dict.fromkeys(split(r) for r in results):
            out[f"{TOTAL} {label}"] = summarize_group([r for r in results if split(r) == label])
    if band_of:
        for label in dict.fromkeys(split(r) for r in results):
            for band in BANDS:
                members = [r for r in results if split(r) == label and band_of.get(r.name) == band]
                if members:
                    out[" ".join(x for x in (TOTAL, label, band) if x)] = summarize_group(members)
    out[TOTAL] = summarize_group(results)
    return out


def is_band(group: str) -> bool:
    """Whether a summary's group is a dynamic band's total (it has its own table)."""
    return group.endswith(BANDS)


def _fmt(x: float, digits: int = 1) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def markdown_table(summaries: dict[str, dict[str, dict]], speed: float, engines: dict[str, str] | None = None) -> str:
    """Rows: checkpoints; column groups: datasets then Total; Success (%), MPJPE_g, MPJPE_l (mm).
    ``engines``: the physics each checkpoint ran on, named in the first line."""
    labels = list(summaries)
    groups = [g for g in next(iter(summaries.values())) if g != TOTAL and not is_band(g)] + [TOTAL]
    head = "| Method | " + " | ".join(f"{g} Succ ↑ | {g} MPJPE_g ↓ | {g} MPJPE_l ↓" for g in groups) + " |"
    sep = "|---|" + "---:|" * (3 * len(groups))
    ran = ""
    if engines:
        names = set(engines.values())
        ran = f" on {names.pop()}" if len(names) == 1 else " on " + ", ".join(f"{k}: {v}" for k, v in engines.items())
    rows = [f"Evaluation at {speed:g}x playback{ran}; MPJPE in mm over successful clips.", "", head, sep]
    for label in labels:
        s = summaries[label]
        cells = []
        for g in groups:
            v = s[g]
            cells += [_fmt(v["success_rate"]), _fmt(v["mpjpe_g"]), _fmt(v["mpjpe_l"])]
        rows.append(f"| {label} | " + " | ".join(cells) + " |")
    head = "| Method | " + " | ".join(f"{g} failed / fell | {g} MPJPE_g all | {g} MPJPE_l all" for g in groups) + " |"
    rows += [
        "",
        "Every clip counted (failed ones too): failures (MPJPE_g > 0.5 m) / falls (pelvis on the "
        "ground), and the all-clip means in mm.",
        "",
        head,
        sep,
    ]
    for label in labels:
        s = summaries[label]
        cells = []
        for g in groups:
            v = s[g]
            cells += [f"{v['failures']} / {v['falls']} of {v['clips']}", _fmt(v["mpjpe_g_all"]), _fmt(v["mpjpe_l_all"])]
        rows.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(rows) + "\n"


def band_table(summaries: dict[str, dict[str, dict]], threshold: float) -> str:
    """The dynamic bands apart (rows: checkpoints): success, failures / falls and MPJPE per band;
    then, for mixture-of-experts policies, the share of frames run with 0, 1, ..., E experts per
    band (FARM's Figure 5, left). Empty where the summaries hold no band."""
    groups = [g for g in next(iter(summaries.values())) if is_band(g)]
    if not groups:
        return ""
    rows = [
        f"By dynamic band: a clip is high-dynamic if its mean joint speed at 1.0x exceeds {threshold:g} m/s. "
        "Success (%), failed / fell of the band's clips, MPJPE (mm) over successful clips.",
        "",
        "| Method | "
        + " | ".join(f"{g} Succ ↑ | {g} failed / fell | {g} MPJPE_g ↓ | {g} MPJPE_l ↓" for g in groups)
        + " |",
        "|---|" + "---:|" * (4 * len(groups)),
    ]
    for label, s in summaries.items():
        cells = []
        for g in groups:
            v = s[g]
            cells += [_fmt(v["success_rate"]), f"{v['failures']} / {v['falls']} of {v['clips']}"]
            cells += [_fmt(v["mpjpe_g"]), _fmt(v["mpjpe_l"])]
        rows.append(f"| {label} | " + " | ".join(cells) + " |")
    moe = {label: s for label, s in summaries.items() if "route_share" in s[TOTAL]}
    if moe:
        experts = len(next(iter(moe.values()))[TOTAL]["route_share"])
        rows += [
            "",
            "Frames by number of active experts (%), and the mean number active, per band.",
            "",
            "| Method | Band | " + " | ".join(f"{k} active" for k in range(experts)) + " | mean |",
            "|---|---|" + "---:|" * (experts + 1),
        ]
        for label, s in moe.items():
            for g in groups:
                share = s[g]["route_share"]
                mean = sum(k * x for k, x in enumerate(share))
                rows.append(f"| {label} | {g} | " + " | ".join(_fmt(100 * x) for x in share) + f" | {mean:.2f} |")
    return "\n".join(rows) + "\n"


def comparison(new: dict[str, dict], old: dict[str, dict]) -> dict[str, dict]:
    """Relative change of every metric of ``new`` against ``old`` per dataset, and the relative
    reduction of the failure rate ((fail_old - fail_new) / fail_old)."""
    out = {}
    for group in new:
        if group not in old:
            continue
        a, b = new[group], old[group]
        row = {m: relative_change(a[m], b[m]) for m in ("success_rate", *METRICS, "mpjpe_g_all", "mpjpe_l_all")}
        fail_new, fail_old = 100.0 - a["success_rate"], 100.0 - b["success_rate"]
        row["failure_rate_reduction"] = (fail_old - fail_new) / fail_old if fail_old > 0 else float("nan")
        out[group] = row
    return out


def comparison_table(new_label: str, old_label: str, new: dict, old: dict) -> str:
    rel = comparison(new, old)
    lines = [
        f"{new_label} vs {old_label}: value (relative change). MPJPE, velocity and acceleration errors "
        "over each run's successful clips (n/a where either has none); the last two over all clips.",
        "",
        "| Dataset | Succ ↑ | MPJPE_g ↓ | MPJPE_l ↓ | Vel err ↓ | Acc err ↓ | Failure-rate reduction "
        "| MPJPE_g all ↓ | MPJPE_l all ↓ |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]

    def cell(group, m):
        r = rel[group][m]
        return f"{_fmt(new[group][m])} ({'n/a' if math.isnan(r) else f'{100 * r:+.1f}%'})"

    for group in rel:
        reduction = rel[group]["failure_rate_reduction"]
        lines.append(
            f"| {group} | "
            + " | ".join(cell(group, m) for m in ("success_rate", *METRICS))
            + f" | {'-' if math.isnan(reduction) else f'{100 * reduction:.1f}%'} | "
            + " | ".join(cell(group, m) for m in ("mpjpe_g_all", "mpjpe_l_all"))
            + " |"
        )
    return "\n".join(lines) + "\n"


# The per-clip CSV's columns (benchmarks/eval_groups.py reads them back)
CLIP_CSV_FIELDS = (
    "clip",
    "dataset",
    "clip_frames",  # the clip's stored frames (as data import and inspect count them)
    "steps",  # env steps played after the first frame (1/30 s each): clip_frames - 1 at 1x
    "survived_steps",  # steps before MPJPE_g first exceeded 0.5 m (= steps on success)
    "success",
    "fell",
    "max_mpjpe_g_m",
    "mpjpe_g_mm",
    "mpjpe_l_mm",
    "vel_error_mm_per_frame",
    "acc_error_mm_per_frame2",
    "mean_joint_speed_m_s",
    "route_share",
)


def write_clip_csv(results: list[ClipResult], path: Path) -> None:
    with atomic_path(path, suffix=".csv") as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CLIP_CSV_FIELDS)
        for r in results:
            share = "" if r.route_share is None else " ".join(f"{x:.4f}" for x in r.route_share)
            w.writerow(
                [
                    r.name,
                    r.dataset,
                    r.clip_frames,
                    r.frames,
                    r.survived_frames,
                    int(r.success),
                    int(r.fell),
                    f"{r.max_mpjpe_g:.4f}",
                    f"{r.mpjpe_g:.2f}",
                    f"{r.mpjpe_l:.2f}",
                    f"{r.vel_error:.3f}",
                    f"{r.acc_error:.3f}",
                    f"{r.mean_joint_speed:.4f}",
                    share,
                ]
            )


def read_clip_csv(path: Path) -> list[ClipResult]:
    """The results a per-clip CSV of ``write_clip_csv`` holds (their traces are not in it); a
    ValueError naming the file, and the line where one is at fault."""
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise ValueError(f"{path}: cannot read the per-clip CSV ({e})") from e
    if not rows or not set(CLIP_CSV_FIELDS) <= set(rows[0]):
        raise ValueError(f"{path}: not an evaluation's per-clip CSV (needs the columns {', '.join(CLIP_CSV_FIELDS)})")
    results = []
    for line, r in enumerate(rows, start=2):
        try:
            share = [float(x) for x in r["route_share"].split()] or None
            result = ClipResult(
                name=r["clip"],
                dataset=r["dataset"],
                frames=int(r["steps"]),
                success=_flag(r["success"]),
                fell=_flag(r["fell"]),
                max_mpjpe_g=float(r["max_mpjpe_g_m"]),
                mpjpe_g=float(r["mpjpe_g_mm"]),
                mpjpe_l=float(r["mpjpe_l_mm"]),
                vel_error=float(r["vel_error_mm_per_frame"]),
                acc_error=float(r["acc_error_mm_per_frame2"]),
                mean_joint_speed=float(r["mean_joint_speed_m_s"]),
                survived_frames=int(r["survived_steps"]),
                route_share=share,
                clip_frames=int(r["clip_frames"]),
            )
        except (AttributeError, TypeError, ValueError) as e:  # a short row's cells are None
            raise ValueError(f"{path}: line {line}: {e}") from e
        if not math.isfinite(result.mean_joint_speed):
            raise ValueError(f"{path}: line {line}: clip {result.name!r} has a non-finite mean joint speed")
        if result.success and not math.isfinite(result.mpjpe_g + result.mpjpe_l):
            raise ValueError(f"{path}: line {line}: clip {result.name!r} succeeded with a non-finite MPJPE")
        results.append(result)
    return results


def _flag(cell: str) -> bool:
    if cell not in ("0", "1"):
        raise ValueError(f"a success or fall cell is {cell!r}, not 0 or 1")
    return cell == "1"


def json_safe(x):
    """NaN and inf (no value: e.g. the MPJPE of successful clips when none succeeded) as null, so
    that the summary is valid JSON; numpy scalars as plain numbers."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
