"""benchmarks/eval_groups.py: an evaluation's clips regrouped by split, earlier split, family and band."""

import csv
import json
import sys
from pathlib import Path

import pytest

from farm_warp.motion.splits import Split, write_split

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import eval_groups  # noqa: E402

FIELDS = ["clip", "dataset", "success", "fell", "mpjpe_g_mm", "mpjpe_l_mm", "mean_joint_speed_m_s"]
# clip: (success, fell, MPJPE_g, MPJPE_l, mean joint speed as played at 1.5x)
CLIPS = {
    "walk_a": (1, 0, 40.0, 20.0, 1.2),  # 0.8 m/s at 1.0x: low-dynamic
    "walk_b": (0, 1, 900.0, 500.0, 1.5),  # 1.0 m/s: low
    "run_a": (1, 0, 80.0, 30.0, 2.4),  # 1.6 m/s: high
    "run_b": (1, 0, 60.0, 50.0, 1.8),  # 1.2 m/s: low, though above the threshold as played
    "kick_a": (0, 0, 700.0, 300.0, 3.0),  # 2.0 m/s: high
}


@pytest.fixture
def evaluation(tmp_path):
    out = tmp_path / "eval"
    out.mkdir()
    summary = {"speed": 1.5, "band_threshold_m_s": 1.25, "checkpoints": {"b": "b.pt"}, "physics": {"b": "mujoco_c"}}
    (out / "summary.json").write_text(json.dumps(summary | {"motions": ["m.npz"]}))
    with open(out / "clips_b.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(FIELDS)
        for clip, values in CLIPS.items():
            w.writerow([clip, "d", *values])
    families = {c: c.split("_")[0] for c in CLIPS}
    write_split(Split(["walk_a", "run_a"], ["walk_b", "run_b", "kick_a"], families), tmp_path / "new.json")
    write_split(Split(["walk_b"], ["run_b"], families), tmp_path / "old.json")
    return out, tmp_path / "new.json", tmp_path / "old.json"


def rows(path: Path) -> dict[tuple[str, str], dict]:
    return {(r["clips_of"], r["band"]): r for r in map(json.loads, path.read_text().splitlines())}


def test_groups_count_successes_falls_and_errors_of_successful_clips(evaluation, tmp_path):
    out, new, old = evaluation
    jsonl = tmp_path / "groups.jsonl"
    argv = [str(out), "--split", str(new), "--seen-split", str(old), "--seen-name", "old", "--families", "--out"]
    eval_groups.main([*argv, str(jsonl)])
    got = rows(jsonl)
    val = got[("validation", "all")]
    assert (val["clips"], val["succeeded"], val["falls"]) == (3, 1, 1)
    assert val["mpjpe_g_mm"] == 60.0 and val["mpjpe_l_mm"] == 50.0  # run_b alone succeeded
    # the band comes from the speed at 1.0x: run_b is low-dynamic though played above 1.25 m/s
    assert got[("validation", "low-dynamic")]["clips"] == 2 and got[("validation", "high-dynamic")]["clips"] == 1
    assert got[("validation", "high-dynamic")]["mpjpe_g_mm"] is None  # kick_a failed: no error to average
    assert got[("validation, old's training clips", "all")]["clips"] == 1  # walk_b
    assert got[("validation, old's validation clips", "all")]["succeeded"] == 1  # run_b
    assert got[("validation, never seen by old", "all")]["clips"] == 1  # kick_a
    assert got[("training", "all")]["success"] == 1.0
    assert got[("training, never seen by old", "all")]["clips"] == 2
    assert got[("validation, family run", "all")]["clips"] == 1
    assert got[("training, family walk", "low-dynamic")]["succeeded"] == 1
    assert ("training, family walk", "high-dynamic") not in got  # no such clip: no row
    assert all(r["label"] == "b" and r["checkpoint"] == "b.pt" and r["physics"] == "mujoco_c" for r in got.values())


def test_bad_inputs_name_the_file(evaluation, tmp_path, capsys):
    out, new, old = evaluation
    with pytest.raises(SystemExit):
        eval_groups.main([str(tmp_path), "--split", str(new)])
    assert "summary.json" in capsys.readouterr().err
    write_split(Split(["walk_a"], ["run_a"]), tmp_path / "short.json")
    with pytest.raises(SystemExit):
        eval_groups.main([str(out), "--split", str(tmp_path / "short.json")])
    assert "3 of the evaluation's 5 clips are in neither split" in capsys.readouterr().err
    (out / "clips_b.csv").unlink()
    with pytest.raises(SystemExit):
        eval_groups.main([str(out), "--split", str(new)])
    assert "clips_b.csv: missing" in capsys.readouterr().err
