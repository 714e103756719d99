"""Training end to end on CPU: a real learning signal, exact resume, mining and FARM fine-tuning."""

import csv
import json

import numpy as np
import pytest
import torch

from farm_warp import train as train_cli
from farm_warp.training.checkpoint import CheckpointError, load_checkpoint, policy_from_checkpoint
from farm_warp.training.config import make_config
from farm_warp.training.runner import Trainer


def _tiny(stage="base", envs=4, horizon=8, **kw):
    cfg = make_config(stage, "small", num_envs=envs, **kw)
    cfg.ppo.horizon = horizon
    cfg.ppo.epochs = 2
    cfg.ppo.minibatches = 2
    return cfg


@pytest.mark.slow
def test_a_short_training_run_learns(embedded_library, tmp_path):
    """40 PPO iterations on two clips: mean reward of the last 5 beats the first 5 by a margin."""
    torch.set_num_threads(1)  # reproducible timing-independent run; the env uses the other core
    cfg = make_config("base", "small", iterations=40, seed=0)
    motions = embedded_library.select(["walk", "run"])
    trainer = Trainer(cfg, motions, "cpu", tmp_path, progress=False)
    rewards, mpjpe = [], []
    for _ in range(cfg.iterations):
        v = trainer.train_iteration()
        rewards.append(v["train/reward"])
        mpjpe.append(v["tracking/mpjpe_g_mm"])
    first, last = np.mean(rewards[:5]), np.mean(rewards[-5:])
    assert last > first + 0.03, f"no learning signal: reward {first:.3f} -> {last:.3f}"
    assert np.mean(mpjpe[-5:]) < np.mean(mpjpe[:5]) - 10, "tracking error should drop"
    lines = (tmp_path / "progress.csv").read_text().splitlines()
    assert len(lines) == 41 and "reward/pos" in lines[0] and "perf/env_steps_per_s" in lines[0]
    assert any(p.name.startswith("events") for p in (tmp_path / "tensorboard").iterdir())


def test_resume_continues_exactly(embedded_library, tmp_path):
    motions = embedded_library.select(["walk", "kick", "jump"])
    straight = Trainer(_tiny(iterations=4), motions, "cpu", tmp_path / "a", progress=False)
    straight.train()
    first = Trainer(_tiny(iterations=2), motions, "cpu", tmp_path / "b", progress=False)
    first.train()
    ckpt = load_checkpoint(tmp_path / "b")
    assert ckpt["iteration"] == 2
    cfg = _tiny(iterations=4)
    resumed = Trainer(cfg, motions, "cpu", tmp_path / "b", resume=ckpt, progress=False)
    resumed.train()
    for (k, a), b in zip(straight.policy.state_dict().items(), resumed.policy.state_dict().values(), strict=True):
        assert torch.equal(a, b), f"{k} differs after resume"
    for k, v in straight.env.state_dict().items():
        assert torch.equal(v, resumed.env.state_dict()[k]), k
    a_rows = list(csv.DictReader(open(tmp_path / "a" / "progress.csv")))
    b_rows = list(csv.DictReader(open(tmp_path / "b" / "progress.csv")))
    assert [r["iteration"] for r in b_rows] == ["1", "2", "3", "4"]
    for ra, rb in zip(a_rows, b_rows, strict=True):  # the same numbers, timings aside
        for key in ("train/reward", "loss/actor_loss", "loss/critic_loss", "episode/length"):
            assert ra[key] == rb[key], (ra["iteration"], key)


def test_resume_refuses_other_motions(embedded_library, tmp_path):
    t = Trainer(_tiny(iterations=1), embedded_library.select(["walk"]), "cpu", tmp_path, progress=False)
    t.train()
    with pytest.raises(CheckpointError, match="other motions"):
        Trainer(_tiny(iterations=2), embedded_library.select(["run"]), "cpu", tmp_path, resume=load_checkpoint(tmp_path),
                progress=False)  # fmt: skip


def test_checkpoints_are_safe_to_load_and_bad_ones_are_named(embedded_library, tmp_path):
    t = Trainer(_tiny(iterations=1), embedded_library.select(["walk"]), "cpu", tmp_path, progress=False)
    t.train()
    path = tmp_path / "checkpoints" / "latest.pt"
    ckpt = torch.load(path, weights_only=True)  # plain tensors and containers only
    assert ckpt["format"] == "farm_warp.checkpoint/1" and ckpt["motion_manifest"][0]["name"] == "walk"
    policy = policy_from_checkpoint(load_checkpoint(path), "cpu")
    assert torch.equal(policy.state_dict()["log_std"], t.policy.state_dict()["log_std"])
    assert not list((tmp_path / "checkpoints").glob(".*"))  # no temporary files left behind
    bad = tmp_path / "bad.pt"
    bad.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(CheckpointError, match="bad.pt: cannot be read"):
        load_checkpoint(bad)
    torch.save({"weights": torch.zeros(3)}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="not a farm_warp checkpoint"):
        load_checkpoint(tmp_path / "other.pt")


def test_mine_then_farm_from_the_cli(embedded_library, tmp_path, capsys):
    base_dir, mine_dir, farm_dir = tmp_path / "base", tmp_path / "mine", tmp_path / "farm"
    assert train_cli.main(["--stage", "base", "--num-envs", "4", "--iterations", "1", "--out", str(base_dir),
                           "--quiet"]) == 0  # fmt: skip
    assert train_cli.main(["--stage", "mine", "--base-checkpoint", str(base_dir), "--out", str(mine_dir),
                           "--quiet"]) == 0  # fmt: skip
    report = json.loads((mine_dir / "mined_clips.json").read_text())
    assert report["speed"] == 1.25 and len(report["per_clip"]) == 15
    assert report["clips"], "an untrained base policy fails some clip at 1.25x"
    mined = {r["name"] for r in report["per_clip"] if r["max_mpjpe_g_m"] > 0.5}
    assert mined == set(report["clips"])
    assert train_cli.main(["--stage", "farm", "--base-checkpoint", str(base_dir), "--clips",
                           str(mine_dir / "mined_clips.json"), "--num-envs", "4", "--iterations", "2",
                           "--out", str(farm_dir), "--quiet"]) == 0  # fmt: skip
    ckpt = load_checkpoint(farm_dir)
    assert ckpt["is_moe"] and [m["name"] for m in ckpt["motion_manifest"]] == report["clips"]
    assert ckpt["config"]["env"]["speed_min"] == 1.0 and ckpt["config"]["env"]["speed_max"] == 1.5
    assert ckpt["config"]["ppo"]["actor_lr"] == pytest.approx(5 * 1e-5)
    header = (farm_dir / "progress.csv").read_text().splitlines()[0]
    assert "moe/experts_0" in header and "moe/experts_2" in header and "ppo/router_accuracy" in header
    # resuming the farm run continues on the mined subset
    assert train_cli.main(["--resume", str(farm_dir), "--iterations", "3", "--quiet"]) == 0
    assert load_checkpoint(farm_dir)["iteration"] == 3


def test_cli_help_and_bad_input(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        train_cli.main(["--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    assert "--stage" in text and "mined_clips.json" in text and "--resume" in text
    assert train_cli.main(["--motions", str(tmp_path / "nowhere"), "--quiet"]) == 2
    assert "nowhere: no such file or folder" in capsys.readouterr().err
    assert train_cli.main(["--stage", "farm", "--quiet"]) == 2
    assert "--base-checkpoint" in capsys.readouterr().err
