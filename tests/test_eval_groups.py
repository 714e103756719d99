"""benchmarks/eval_groups.py: an evaluation's clips regrouped by split, earlier split, family and band."""

import csv
import json
import sys
from pathlib import Path

import pytest

from farm_warp.evaluation.report import CLIP_CSV_FIELDS
from farm_warp.motion.splits import Split, write_split

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import eval_groups  # noqa: E402

SPEED, THRESHOLD = 1.5, 1.4  # played at 1.5x; a band threshold other than the default 1.25
# clip: (success, fell, MPJPE_g, MPJPE_l, mean joint speed as played at 1.5x); the band at 1.0x
CLIPS = {
    "walk_a": (1, 0, 40.0, 20.0, 1.2),  # training; 0.8 m/s: low
    "run_a": (1, 0, 80.0, 30.0, 2.4),  # training; 1.6: high
    "walk_b": (0, 1, 900.0, 500.0, 1.5),  # validation; 1.0: low
    "run_b": (1, 0, 43.46, 50.0, 1.8),  # validation; 1.2: low, though above 1.4 as played
    "jog_a": (1, 0, 43.50, 40.0, 1.95),  # validation; 1.3: low at 1.4 (high at the default 1.25)
    "kick_a": (0, 1, 700.0, 300.0, 3.0),  # validation; 2.0: high
}
BAND_COUNTS = {"validation": (3, 1), "train": (1, 1)}  # (low, high), as evaluate's summary counts them


def write_eval(out: Path, counts=BAND_COUNTS, speed_cell=None) -> None:
    results = {}
    for label in ("b", "f"):
        bands = {
            f"Total {k} {b}": {"clips": n}
            for k, ns in counts.items()
            for b, n in zip(("low-dynamic", "high-dynamic"), ns, strict=True)
        }
        results[label] = bands
    summary = {"speed": SPEED, "band_threshold_m_s": THRESHOLD, "motions": ["m.npz"], "results": results}
    summary |= {"checkpoints": {"b": "b.pt", "f": "f.pt"}, "physics": {"b": "mujoco_c", "f": "mujoco_c"}}
    (out / "summary.json").write_text(json.dumps(summary))
    for label in ("b", "f"):
        with open(out / f"clips_{label}.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(CLIP_CSV_FIELDS)
            for clip, (ok, fell, g, lo, v) in CLIPS.items():
                if label == "f":  # a second checkpoint that tracks every clip
                    ok, fell = 1, 0
                speed = speed_cell if speed_cell and clip == "kick_a" else v
                w.writerow([clip, "d", 91, 90, 90 if ok else 30, ok, fell, 0.3, g, lo, 1.0, 1.0, speed, ""])


@pytest.fixture
def evaluation(tmp_path):
    out = tmp_path / "eval"
    out.mkdir()
    write_eval(out)
    families = {c: c.split("_")[0] for c in CLIPS}
    validation = ["walk_b", "run_b", "jog_a", "kick_a"]
    write_split(Split(["walk_a", "run_a"], validation, families), tmp_path / "new.json")
    write_split(Split(["walk_b"], ["run_b"], families), tmp_path / "old.json")
    return out, tmp_path / "new.json", tmp_path / "old.json"


def records(path: Path, label: str = "b") -> dict[tuple[str, str], dict]:
    rows = map(json.loads, path.read_text().splitlines())
    return {(r["clips_of"], r["band"]): r for r in rows if r["label"] == label}


def test_groups_count_successes_falls_and_errors_of_successful_clips(evaluation, tmp_path, capsys):
    out, new, old = evaluation
    jsonl = tmp_path / "groups.jsonl"
    argv = [str(out), "--split", str(new), "--seen-split", str(old), "--seen-name", "old", "--families"]
    eval_groups.main([*argv, "--out", str(jsonl)])
    got = records(jsonl)
    val = got[("validation", "all")]
    assert (val["clips"], val["succeeded"], val["falls"], val["success"]) == (4, 2, 2, 0.5)
    assert val["mpjpe_g_mm"] == 43.5 and val["mpjpe_l_mm"] == 45.0  # run_b and jog_a, the successful ones
    # bands at 1.0x against the summary's threshold: run_b and jog_a are low-dynamic
    low, high = got[("validation", "low-dynamic")], got[("validation", "high-dynamic")]
    assert (low["clips"], low["succeeded"], low["success"]) == (3, 2, 0.6667)
    assert (high["clips"], high["mpjpe_g_mm"]) == (1, None)  # kick_a failed: no error to average
    assert got[("validation, old's training clips", "all")]["clips"] == 1  # walk_b
    assert got[("validation, old's validation clips", "all")]["succeeded"] == 1  # run_b
    unseen = got[("validation, never seen by old", "all")]  # jog_a, kick_a
    assert (unseen["clips"], unseen["success"], unseen["falls"]) == (2, 0.5, 1)
    assert got[("training", "all")]["falls"] == 0 and got[("training, never seen by old", "all")]["clips"] == 2
    assert got[("validation, family run", "all")]["clips"] == 1
    assert got[("training, family walk", "low-dynamic")]["succeeded"] == 1
    assert ("training, family walk", "high-dynamic") not in got  # no such clip: no row
    assert all(r["checkpoint"] == "b.pt" and r["physics"] == "mujoco_c" for r in got.values())
    other = records(jsonl, "f")  # each checkpoint on its own clips
    assert other[("validation", "all")]["success"] == 1.0 and other[("validation", "all")]["falls"] == 0
    # the table rounds the exact mean once: 43.48 mm is 43, not 43.5 -> 44
    table = capsys.readouterr().out
    assert "| b | validation | 50.0% of 4, 43 mm, 2 falls |" in table
    assert "| f | validation | 100.0% of 4, 422 mm, 0 falls |" in table  # f also succeeds on walk_b and kick_a


def one_line_error(argv) -> str:
    with pytest.raises(SystemExit) as e:
        eval_groups.main(argv)
    message = e.value.code
    assert isinstance(message, str) and message.startswith("eval_groups.py: ") and "\n" not in message
    return message


def test_bad_inputs_name_the_file_in_one_line(evaluation, tmp_path):
    out, new, old = evaluation
    assert "summary.json" in one_line_error([str(tmp_path), "--split", str(new)])
    write_split(Split(["walk_a"], ["run_a"]), tmp_path / "short.json")
    message = one_line_error([str(out), "--split", str(tmp_path / "short.json")])
    assert "short.json" in message and "4 of the evaluation's 6 clips are in neither split" in message
    assert "lists no families" in one_line_error([str(out), "--split", str(tmp_path / "short.json"), "--families"])
    write_eval(out, counts={"validation": (2, 2), "train": (1, 1)})  # evaluate put a clip in the other band
    message = one_line_error([str(out), "--split", str(new)])
    assert "clips_b.csv" in message and "3 validation clips are low-dynamic here, the summary counts 2" in message
    write_eval(out, speed_cell="fast")
    assert "clips_b.csv: line 7" in one_line_error([str(out), "--split", str(new)])
    (out / "clips_b.csv").unlink()
    assert "clips_b.csv: missing" in one_line_error([str(out), "--split", str(new)])
