"""Train / validation splits: stratified by dataset and family, deterministic, checked on load."""

import json
from pathlib import Path

import pytest

from farm_warp.motion.splits import Split, make_grouped_split, make_split, read_split, shared_groups, write_split


def corpus():
    families, datasets = {}, {}
    for i in range(20):
        families[f"walk_{i}"], datasets[f"walk_{i}"] = "walk", "a"
    for i in range(3):
        families[f"spin_{i}"], datasets[f"spin_{i}"] = "spin", "a"
    families["flip_0"], datasets["flip_0"] = "flip", "b"
    for i in range(7):
        families[f"b_walk_{i}"], datasets[f"b_walk_{i}"] = "walk", "b"
    return families, datasets


def test_every_family_of_two_or_more_is_in_both_lists(tmp_path):
    families, datasets = corpus()
    split = make_split(families, datasets, validation_share=0.15, seed=1)
    val = set(split.validation)
    assert len([n for n in val if n.startswith("walk_")]) == 3  # 15% of 20
    assert len([n for n in val if n.startswith("spin_")]) == 1  # at least one of a small family
    assert len([n for n in val if n.startswith("b_walk_")]) == 1
    assert "flip_0" in split.train  # a family of one stays in training
    assert sorted(split.train + split.validation) == sorted(families)
    assert make_split(families, datasets, validation_share=0.15, seed=1) == split  # deterministic
    path = write_split(split, tmp_path / "s.json", note="test")
    again = read_split(path)
    assert (again.train, again.validation, again.families) == (split.train, split.validation, split.families)
    assert again.label("flip_0") == "train" and again.label("nothing") is None
    with pytest.raises(ValueError, match="2 clips are not in the motions given"):
        again.check(split.train[1:] + split.validation[1:])


def test_bad_split_files_name_the_file_and_the_problem(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    with pytest.raises(ValueError, match="bad.json: not a JSON split file"):
        read_split(bad)
    bad.write_text(json.dumps({"format": "farm_warp.split/1", "train": ["a"], "validation": ["a"]}))
    with pytest.raises(ValueError, match="bad.json: clips in both train and validation"):
        read_split(bad)
    bad.write_text(json.dumps({"train": []}))
    with pytest.raises(ValueError, match="not a split file"):
        read_split(bad)
    with pytest.raises(ValueError, match="no such split file"):
        read_split(tmp_path / "none.json")


def test_a_grouped_split_holds_out_whole_groups():
    groups = {"a1": "a", "a2": "a", "b1": "b", "b2": "b", "c1": "c", "d1": "d"}
    families = {n: "walk" for n in groups}
    split = make_grouped_split(groups, families, {"c"}, keep_in_validation=["a2"])
    assert split.validation == ["a1", "a2", "c1"] and split.train == ["b1", "b2", "d1"]
    assert shared_groups(split, groups) == []
    leaky = Split(["a1", "b1"], ["a2"], families)
    assert shared_groups(leaky, groups) == ["a2"]
    with pytest.raises(ValueError, match="not in the corpus: x"):
        make_grouped_split(groups, families, set(), keep_in_validation=["x"])


SPLITS = Path(__file__).resolve().parents[1] / "benchmarks" / "splits"


def test_corpus_v2_keeps_its_rule():
    """corpus_v2: no validation clip shares its source, content and style with a training clip;
    corpus_v1's validation clips stay in validation; each Bandai dataset's held-out styles are
    in validation whole; and its clips are corpus_v1's and Bandai Namco dataset 2's."""
    v1, v2 = read_split(SPLITS / "corpus_v1.json"), read_split(SPLITS / "corpus_v2.json")
    data = json.loads((SPLITS / "corpus_v2.json").read_text())
    groups = data["groups"]
    assert set(groups) == set(v2.train) | set(v2.validation)
    assert shared_groups(v2, groups) == []
    assert set(v1.validation) <= set(v2.validation)
    new = set(groups) - set(v1.train) - set(v1.validation)
    assert len(new) == 720 and all(groups[n].startswith("bandai2_bvh/") for n in new)
    for dataset, styles in data["held_out_styles"].items():
        assert styles, dataset
        held = [n for n, g in groups.items() if g.startswith(f"{dataset}/") and g.split("/")[2] in styles]
        assert held and set(held) <= set(v2.validation)
    assert {g.split("/")[0] for g in groups.values()} >= {"deepmimic", "asap_smpl", "cmu_bvh", "bandai1_bvh"}


def test_corpus_v2_is_what_make_split_draws_from_the_data(tmp_path, request):
    """The committed file is the script's output on ../shared/data (skipped where it is absent)."""
    import subprocess
    import sys

    from conftest import SHARED_DATA, shared_data

    for name in ("asap_smpl", "cmu_bvh", "bandai1_bvh", "bandai2_bvh"):
        shared_data(name, "*", f"../shared/data/{name}")
    out = tmp_path / "v2.json"
    root = SPLITS.parents[1]
    run = subprocess.run(
        [sys.executable, "benchmarks/make_split.py", "--version", "2", "--data", str(SHARED_DATA), "--out", str(out)],
        cwd=root,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    drawn, committed = json.loads(out.read_text()), json.loads((SPLITS / "corpus_v2.json").read_text())
    assert (drawn["train"], drawn["validation"], drawn["groups"]) == (
        committed["train"],
        committed["validation"],
        committed["groups"],
    )


def test_a_user_splits_their_own_motions_by_dataset_and_dynamic_band(embedded_library, tmp_path, capsys):
    from farm_warp import data as data_cli
    from farm_warp.motion.selection import select_clips
    from farm_warp.motion.stats import clip_bands

    path = tmp_path / "mine.json"
    assert data_cli.main(["split", "embedded", "--out", str(path), "--validation", "0.2", "--quiet"]) == 0
    assert f"wrote {path}: " in capsys.readouterr().out
    split = read_split(path)
    bands = clip_bands(embedded_library)
    assert sorted(split.train + split.validation) == sorted(embedded_library.names)
    assert split.families == bands
    for band in set(bands.values()):  # every band of two clips or more is on both sides
        names = [n for n, b in bands.items() if b == band]
        assert len(names) < 2 or {n in split.validation for n in names} == {True, False}, band
    train, validation = select_clips(embedded_library, split_path=str(path))
    assert validation is not None and sorted(validation.names) == split.validation
    assert train.names == split.train
    assert data_cli.main(["split", "embedded", "--out", str(tmp_path / "s.txt")]) == 2
    assert "a split file must end in .json" in capsys.readouterr().err
    assert data_cli.main(["split", "embedded", "--out", str(path), "--seed", "1"]) == 2  # runs name it
    assert "the file exists" in capsys.readouterr().err and read_split(path) == split
    families, datasets = corpus()  # however large the share, every group keeps a clip in training
    greedy = make_split(families, datasets, validation_share=0.97)
    for group in ("walk_", "spin_", "b_walk_"):
        assert any(n.startswith(group) for n in greedy.train) and any(n.startswith(group) for n in greedy.validation)
