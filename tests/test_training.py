"""Training end to end on CPU: a real learning signal, exact resume, mining and FARM fine-tuning."""

import csv
import json
from pathlib import Path

import pytest
import torch

from farm_warp import evaluate as evaluate_cli
from farm_warp import train as train_cli
from farm_warp.env.config import RewardConfig, Term
from farm_warp.policy.actor_critic import ActorCritic
from farm_warp.policy.files import (
    CheckpointError,
    base_fingerprint,
    check_pair,
    load_checkpoint,
    policy_from_checkpoint,
    save_weights,
    weights_only,
)
from farm_warp.training.checkpoint import Start, checkpoint_config, upgrade_config
from farm_warp.training.presets import make_config
from farm_warp.training.runner import Trainer
from farm_warp.training.weight_average import WeightAverage
from farm_warp.utils.configs import apply_overrides


def _tiny(stage="base", envs=4, horizon=8, **kw):
    cfg = make_config(stage, "small", num_envs=envs, **kw)
    cfg.ppo.horizon = horizon
    cfg.ppo.epochs = 2
    cfg.ppo.minibatches = 2
    return cfg


@pytest.mark.slow
def test_training_makes_the_evaluation_survive_longer(embedded_library, tmp_path):
    """40 PPO iterations on the walk clip: the deterministic pass from the clip's first frame
    (not the reward, not the length-biased rollout episodes) must survive far longer than the
    same seed's untrained policy. Measured on CPU: 0.49 of the clip's frames before the first
    0.5 m frame untrained, 0.86 within 40 iterations."""
    torch.set_num_threads(1)  # reproducible timing-independent run; the env uses the other core
    cfg = make_config("base", "small", num_envs=32, iterations=40, seed=0)
    cfg.evaluation.every = 10
    trainer = Trainer(cfg, embedded_library.select(["walk"]), "cpu", tmp_path, progress=False)
    trainer.train()
    rows = [r for r in csv.DictReader(open(tmp_path / "progress.csv")) if r["eval/success"]]
    assert [r["iteration"] for r in rows] == ["0", "10", "20", "30", "40"]
    survived = [float(r["eval/survived_share"]) for r in rows]
    error = [float(r["eval/mpjpe_g_all_mm"]) for r in rows]
    assert max(survived[1:]) > survived[0] + 0.2, f"survived share {survived}: no learning"
    assert min(error[1:]) < error[0] - 100, f"MPJPE_g (mm) {error}: no learning"
    header = (tmp_path / "progress.csv").read_text().splitlines()[0]
    assert "reward/pos" in header and "perf/env_steps_per_s" in header and "eval/mpjpe_g_all_mm" in header
    assert any(p.name.startswith("events") for p in (tmp_path / "tensorboard").iterdir())
    assert (tmp_path / "checkpoints" / "best.pt").exists()


@pytest.mark.parametrize(
    "average,bins,physics",
    [(0.0, False, "mujoco_warp"), (0.0, False, "mujoco_c"), (0.5, False, "auto"), (0.0, True, "auto")],
    ids=["raw-weights-mujoco-warp", "raw-weights-mujoco-c", "averaged-weights", "bins-sampled"],
)
def test_resume_continues_exactly(embedded_library, tmp_path, average, bins, physics):
    motions = embedded_library.select(["walk", "kick", "jump"])

    def tiny(iterations):
        cfg = _tiny(iterations=iterations)
        cfg.env.sim.physics = physics
        cfg.weight_average_decay = average
        cfg.env.start_bins.enabled = bins
        if bins:  # and sampled passes, cut mid-schedule: the final pass of a segment changes nothing
            cfg.evaluation.every, cfg.evaluation.sample_clips, cfg.evaluation.full_every = 1, 2, 3
        return cfg

    straight = Trainer(tiny(4), motions, "cpu", tmp_path / "a", progress=False)
    straight.train()
    first = Trainer(tiny(2), motions, "cpu", tmp_path / "b", progress=False)
    first.train()
    ckpt = load_checkpoint(tmp_path / "b")
    assert ckpt["iteration"] == 2
    progress = tmp_path / "b" / "progress.csv"
    width = len(progress.read_text().splitlines()[0].split(","))
    with open(progress, "a") as f:  # a run killed after its checkpoint logged iteration 3 already
        f.write("3" + ",0.5" * (width - 1) + "\n")
    resumed = Trainer(tiny(4), motions, "cpu", tmp_path / "b", start=Start.resume(ckpt), progress=False)
    resumed.train()
    for (k, a), b in zip(straight.policy.state_dict().items(), resumed.policy.state_dict().values(), strict=True):
        assert torch.equal(a, b), f"{k} differs after resume"
    if average:  # the average resumes too, and is what the checkpoint calls its policy
        for (k, a), b in zip(
            straight.average.model.state_dict().items(), resumed.average.model.state_dict().values(), strict=True
        ):
            assert torch.equal(a, b), f"averaged {k} differs after resume"
        saved = load_checkpoint(tmp_path / "b")
        loaded = policy_from_checkpoint(saved, "cpu").state_dict()
        for k, v in resumed.average.model.state_dict().items():
            assert torch.equal(loaded[k], v), f"the checkpoint's policy is not the average ({k})"
        moved = [k for k, v in saved["policy_train"].items() if not torch.equal(v, saved["policy"][k])]
        assert moved, "the average equals the raw weights: it never averaged"
        assert "policy_train" not in weights_only(saved)
        judged = resumed.last_eval["eval/mpjpe_g_all_mm"]  # the final pass: the average's, not the raw weights'
        again = {
            name: resumed.monitor.evaluate(net)["eval/mpjpe_g_all_mm"]
            for name, net in (("average", resumed.average.model), ("raw", resumed.policy))
        }
        assert judged == again["average"] != again["raw"], (judged, again)
    else:
        assert "policy_train" not in ckpt and straight.average is None
    for k, v in straight.env.state_dict().items():
        assert torch.equal(v, resumed.env.state_dict()[k]), k
    a_rows = list(csv.DictReader(open(tmp_path / "a" / "progress.csv")))
    b_rows = list(csv.DictReader(open(tmp_path / "b" / "progress.csv")))
    assert [r["iteration"] for r in b_rows] == ["0", "1", "2", "3", "4"]  # row 0: the untrained policy
    for ra, rb in zip(a_rows, b_rows, strict=True):  # the same numbers, timings aside
        for key in ("train/reward", "loss/actor_loss", "loss/critic_loss", "episode/length"):
            assert ra[key] == rb[key], (ra["iteration"], key)
    assert a_rows[-1]["eval/mpjpe_g_all_mm"] == b_rows[-1]["eval/mpjpe_g_all_mm"]  # the final policy's pass
    if bins:  # the bins learnt where episodes fail, and the start distribution is logged
        assert resumed.env.start_bins.failure_rates().max() > 0
        for ra, rb in zip(a_rows[1:], b_rows[1:], strict=True):
            assert ra["starts/entropy"] == rb["starts/entropy"] and float(ra["starts/top10_share"]) > 0


def test_weight_average_is_the_exponential_mean_of_the_iterates():
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.BatchNorm1d(4))  # float and integer buffers
    average = WeightAverage(net, 0.75)
    expected = {k: v.clone().double() for k, v in net.state_dict().items()}
    for _ in range(3):
        with torch.no_grad():
            for p in net.parameters():
                p.add_(torch.randn_like(p))
        net(torch.randn(5, 3))  # training mode: moves the running statistics and the batch count
        average.update(net)
        for k, v in net.state_dict().items():
            expected[k] = 0.75 * expected[k] + 0.25 * v.double() if v.is_floating_point() else v.clone()
    for k, v in average.model.state_dict().items():
        if v.is_floating_point():
            torch.testing.assert_close(v.double(), expected[k], rtol=1e-6, atol=1e-6, msg=k)
        else:
            assert torch.equal(v, expected[k]), k
    assert not torch.equal(average.model[0].weight, net[0].weight), "the average must not follow the raw weights"
    assert not any(p.requires_grad for p in average.model.parameters())
    for bad in (0.0, 1.0, -0.5):
        with pytest.raises(ValueError, match="decay"):
            WeightAverage(net, bad)


def test_nan_actions_stop_training_before_the_update(embedded_library, tmp_path):
    """The rollout checks its actions once (no device sync per step): a NaN in one env's action
    stops training with a clear error before any update, and the policy is left untouched."""
    cfg = _tiny(iterations=2)
    cfg.evaluation.every = 0
    trainer = Trainer(cfg, embedded_library.select(["walk"]), "cpu", tmp_path, progress=False)
    act, calls = trainer.ppo.act, []

    def poisoned_act(obs):
        actions, *rest = act(obs)
        calls.append(1)
        if len(calls) == 3:
            actions = actions.clone()
            actions[1, 7] = float("nan")
        return (actions, *rest)

    trainer.ppo.act = poisoned_act  # the rollout's forward
    before = {k: v.clone() for k, v in trainer.policy.state_dict().items()}
    with pytest.raises(FloatingPointError, match=r"NaN or inf actions in 1 env-steps of iteration 1"):
        trainer.train_iteration()
    assert len(calls) == cfg.ppo.horizon, "the rollout must not stop at the bad step (that would sync)"
    for k, v in trainer.policy.state_dict().items():
        assert torch.equal(v, before[k]), f"{k} changed: the update ran on NaN actions"
    trainer.env.config.check_actions = False  # the check is the config's: off, the same rollout passes
    trainer.storage.clear()
    trainer.rollout()


def test_resume_refuses_other_motions(embedded_library, tmp_path):
    t = Trainer(_tiny(iterations=1), embedded_library.select(["walk"]), "cpu", tmp_path, progress=False)
    t.train()
    with pytest.raises(CheckpointError, match="other motions"):
        Trainer(
            _tiny(iterations=2),
            embedded_library.select(["run"]),
            "cpu",
            tmp_path,
            start=Start.resume(load_checkpoint(tmp_path)),
            progress=False,
        )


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
    with pytest.raises(CheckpointError, match="bad.pt: is truncated or damaged") as e:
        load_checkpoint(bad)
    assert "\n" not in str(e.value)
    torch.save({"weights": torch.zeros(3)}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="not a farm_warp checkpoint"):
        load_checkpoint(tmp_path / "other.pt")


def test_configs_from_before_the_reward_table_load_with_the_same_reward():
    """base_fast.pt was written with flat w_<term> / k_<term> keys and power_coef / power_free_steps;
    it reads as today's table, each term a Term (power a penalty without a scale)."""
    ckpt = load_checkpoint(Path(__file__).parents[1] / "checkpoints" / "base_fast.pt")
    assert "w_pos" in ckpt["config"]["env"]["reward"]
    reward = checkpoint_config(ckpt).env.reward
    # the defaults have not moved since, but for the power penalty's cap (added later: None there)
    assert reward == RewardConfig().with_terms(power=Term(1e-5, None, 5))
    flat = {"w_pos": 0.7, "k_pos": 50.0, "power_coef": 2e-5, "power_free_steps": 3}
    assert upgrade_config({"env": {"reward": flat}})["env"]["reward"] == {
        "pos": {"weight": 0.7, "scale": 50.0},
        "power": {"weight": 2e-5, "scale": None, "free_steps": 3},
    }
    # the table with power beside it (written between the two)
    between = {"pos": {"weight": 0.7, "scale": 50.0}, "power_coef": 2e-5, "power_free_steps": 5}
    power = upgrade_config({"env": {"reward": between}})["env"]["reward"]["power"]
    assert power == {"weight": 2e-5, "scale": None, "free_steps": 5}
    cfg = checkpoint_config(ckpt)
    apply_overrides(cfg, ["env.reward.vel.weight=0.25"])
    assert cfg.env.reward.vel == Term(0.25, 0.5)


def test_mine_then_farm_from_the_cli(embedded_library, tmp_path, capsys):
    base_dir, mine_dir, farm_dir = tmp_path / "base", tmp_path / "mine", tmp_path / "farm"
    assert (
        train_cli.main(
            [
                "--stage",
                "base",
                "--num-envs",
                "4",
                "--iterations",
                "1",
                "--out",
                str(base_dir),
                "--set",
                "policy.token_dim=32",
                "--quiet",
            ]
        )
        == 0
    )
    assert (
        train_cli.main(["--stage", "mine", "--base-checkpoint", str(base_dir), "--out", str(mine_dir), "--quiet"]) == 0
    )
    report = json.loads((mine_dir / "mined_clips.json").read_text())
    assert report["speed"] == 1.25 and len(report["per_clip"]) == 15
    assert report["clips"], "an untrained base policy fails some clip at 1.25x"
    some = [report["per_clip"][0]["name"], report["per_clip"][-1]["name"]]
    assert (
        train_cli.main(
            [
                "--stage",
                "mine",
                "--base-checkpoint",
                str(base_dir),
                "--out",
                str(tmp_path / "some"),
                "--clips",
                *some,
                "--quiet",
            ]
        )
        == 0
    )
    subset = json.loads((tmp_path / "some" / "mined_clips.json").read_text())["per_clip"]
    assert [c["name"] for c in subset] == some
    # the same deterministic play (equal here; a tolerance for the CPU's batch-size-dependent rounding)
    assert [c["max_mpjpe_g_m"] for c in subset] == pytest.approx(
        [report["per_clip"][0]["max_mpjpe_g_m"], report["per_clip"][-1]["max_mpjpe_g_m"]], rel=0.05
    )
    assert (
        train_cli.main(
            [
                "--stage",
                "farm",
                "--base-checkpoint",
                str(base_dir),
                "--clips",
                str(mine_dir / "mined_clips.json"),
                "--num-envs",
                "4",
                "--iterations",
                "2",
                "--out",
                str(farm_dir),
                "--quiet",
            ]
        )
        == 0
    )
    ckpt = load_checkpoint(farm_dir)
    assert ckpt["config"]["policy"]["kind"] == "residual_moe" and "is_moe" not in ckpt
    assert [m["name"] for m in ckpt["motion_manifest"]] == report["clips"]
    assert ckpt["config"]["env"]["speed_min"] == 1.0 and ckpt["config"]["env"]["speed_max"] == 1.5
    assert ckpt["config"]["ppo"]["actor_lr"] == pytest.approx(5 * 1e-5)
    # FARM continues its base: the base's preset and its policy sizes (the experts copy its transformer)
    assert ckpt["config"]["preset"] == "small" and ckpt["config"]["policy"]["token_dim"] == 32
    header = (farm_dir / "progress.csv").read_text().splitlines()[0]
    assert "moe/experts_0" in header and "moe/experts_2" in header and "ppo/router_accuracy" in header
    # the FARM file records its base's weights (a float16 export of the base has the same fingerprint);
    # evaluate warns when a FARM file is compared with another base
    base = load_checkpoint(base_dir)
    assert ckpt["base_fingerprint"] == base_fingerprint(base["policy"])
    save_weights(base, tmp_path / "base16.pt")
    assert check_pair(load_checkpoint(tmp_path / "base16.pt"), ckpt) is None
    save_weights(ckpt, tmp_path / "farm16.pt")
    assert load_checkpoint(tmp_path / "farm16.pt")["base_fingerprint"] == ckpt["base_fingerprint"]
    other = {**base, "policy": {k: v + 1e-2 if v.is_floating_point() else v for k, v in base["policy"].items()}}
    assert "not FARM against its own base" in check_pair(other, ckpt)
    assert "does not record which base" in check_pair(base, {k: v for k, v in ckpt.items() if k != "base_fingerprint"})
    torch.save({**other, "path": None}, tmp_path / "other.pt")
    capsys.readouterr()
    assert (
        evaluate_cli.main(
            [
                "--checkpoint",
                str(tmp_path / "other.pt"),
                "--checkpoint",
                str(tmp_path / "farm16.pt"),
                "--clips",
                report["clips"][0],
                "--out",
                str(tmp_path / "eval"),
                "--quiet",
            ]
        )
        == 0
    )
    assert "warning: " in capsys.readouterr().err
    # resuming the farm run continues on the mined subset
    assert train_cli.main(["--resume", str(farm_dir), "--iterations", "3", "--quiet"]) == 0
    assert load_checkpoint(farm_dir)["iteration"] == 3
    assert load_checkpoint(farm_dir)["base_fingerprint"] == ckpt["base_fingerprint"]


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
    # flags that would have no effect on this stage are refused, not dropped
    assert train_cli.main(["--speed", "1.5", "--quiet"]) == 2
    assert "--speed is the playback speed of --stage mine" in capsys.readouterr().err
    (tmp_path / "base.pt").write_bytes(b"")  # present: the flag's misuse is the error, not the file
    assert train_cli.main(["--base-checkpoint", str(tmp_path / "base.pt"), "--quiet"]) == 2
    assert "a base run starts from a policy with --init-from" in capsys.readouterr().err
    assert (
        train_cli.main(
            [
                "--stage",
                "mine",
                "--base-checkpoint",
                str(tmp_path / "base.pt"),
                "--preset",
                "paper",
                "--num-envs",
                "64",
                "--set",
                "ppo.epochs=1",
                "--quiet",
            ]
        )
        == 2
    )
    assert "--preset, --num-envs, --set would not take effect" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, flag",
    [
        (["--num-envs", "0"], "--num-envs"),
        (["--iterations", "0"], "--iterations"),
        (["--num-envs", "x"], "--num-envs"),
        (["--target-success", "1.5"], "--target-success"),
        (["--time-limit", "-1"], "--time-limit"),
        (["--speed", "0"], "--speed"),
        (["--eval-every", "-2"], "--eval-every"),
        (["--stop-after", "nan"], "--stop-after"),
    ],
)
def test_out_of_range_flags_exit_2_naming_the_flag(argv, flag, capsys):
    with pytest.raises(SystemExit) as e:
        train_cli.main(argv)
    assert e.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and f"argument {flag}" in lines[0] and "--help" in lines[0], lines  # no usage block


def test_set_overrides_are_checked_by_name(capsys):
    assert train_cli.main(["--set", "ppo.actr_lr=1", "--quiet"]) == 2
    assert "ppo has no setting 'actr_lr'" in capsys.readouterr().err
    assert train_cli.main(["--set", "env.num_envs=0", "--quiet"]) == 2
    assert "num_envs" in capsys.readouterr().err


def test_compiling_the_gathered_moe_is_refused():
    cfg = make_config("farm", "small", num_envs=4)
    cfg.ppo.compile = True
    cfg.validate()  # the dense experts (the default) have static shapes
    cfg.policy.moe.execution = "gather"
    with pytest.raises(ValueError, match="ppo.compile needs .* use policy.moe.execution=dense"):
        cfg.validate()
    cfg.ppo.compile, cfg.ppo.compile_rollout = False, True
    with pytest.raises(ValueError, match=r"ppo.compile_rollout needs .*--set ppo.compile_rollout=false\)"):
        cfg.validate()
    cfg.ppo.compile = True  # both named at once (the wide preset compiles both)
    with pytest.raises(
        ValueError, match=r"compile and ppo.compile_rollout need .*=false --set ppo.compile_rollout=false\)"
    ):
        cfg.validate()


def test_in_training_evaluation_speed_follows_the_stage():
    from farm_warp.training.presets import make_config

    assert make_config("base", "small").evaluation_speed == 1.0
    farm = make_config("farm", "small")
    assert farm.evaluation_speed == 1.25  # the middle of v ~ U[1, 1.5]: the mining speed
    farm.evaluation.speed = 1.5
    assert farm.evaluation_speed == 1.5
    farm.evaluation.speed = 0.0
    with pytest.raises(ValueError, match="EvalConfig.speed must be positive"):
        farm.validate()


def test_evaluate_and_data_reject_bad_numbers(capsys):
    from farm_warp import data as data_cli
    from farm_warp import evaluate as eval_cli

    for main, argv, flag in (
        (eval_cli.main, ["--checkpoint", "x", "--speed", "-1"], "--speed"),
        (eval_cli.main, ["--checkpoint", "x", "--max-envs", "0"], "--max-envs"),
        (data_cli.main, ["play", "walk", "--speed", "0"], "--speed"),
    ):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2 and f"argument {flag}" in capsys.readouterr().err


class _ScriptedPolicy(ActorCritic):
    """A real policy whose actions are fixed per env (env i plays clip i in an evaluation): with
    residual targets, a = 0 replays the reference and a = 1 bends every joint by 1 rad, a fall."""

    def __init__(self, shapes, bias: torch.Tensor):
        from farm_warp.training.presets import make_config

        super().__init__(make_config("base", "small").policy, shapes, 69)
        self.bias = bias

    @torch.no_grad()
    def act(self, obs, deterministic=False, generator=None):
        n = obs["self"].shape[0]
        actions = self.bias[:n, None].expand(n, 69).clone()
        return actions, torch.zeros(n), torch.zeros(n), {}


def test_mining_lists_exactly_the_clips_a_policy_fails(embedded_library, tmp_path):
    """The mined list is the set of clips whose MPJPE_g exceeds 0.5 m, on a policy whose failures
    are known in advance: it replays (short, calm) clips it tracks and collapses on the others."""
    from farm_warp.env import EnvConfig
    from farm_warp.motion.clip import Clip
    from farm_warp.motion.library import MotionLibrary
    from farm_warp.training.mining import mine_with_policy

    names = ["walk", "punch", "kick", "getup_faceup", "jump", "crawl"]
    collapse = {"punch", "jump", "crawl"}
    clips = []
    for name in names:
        arrays = embedded_library.clip_arrays(embedded_library.names.index(name))
        frames = 40 if name in collapse else 12  # a fall needs time; a replay stays close at first
        part = {k: v[:frames].copy() for k, v in arrays.items()}
        clips.append(
            Clip(
                name=name,
                source="test",
                root_pos=part["body_pos"][:, 0].copy(),
                root_quat=part["body_quat"][:, 0].copy(),
                **part,
            )
        )
    motions = MotionLibrary.from_clips(clips, dataset="test")
    cfg = EnvConfig(residual_actions=True)
    cfg.sim.action_scale = 1.0
    shapes = {"self": (358,), "targets": (15, 433), "terrain": (256,)}
    policy = _ScriptedPolicy(shapes, torch.tensor([1.0 if n in collapse else 0.0 for n in names]))
    report = mine_with_policy(policy, cfg, motions, "cpu", tmp_path / "mined.json", speed=1.25, progress=False)
    assert set(report["clips"]) == collapse, report["per_clip"]
    assert json.loads((tmp_path / "mined.json").read_text())["clips"] == report["clips"]
    margins = {r["name"]: r["max_mpjpe_g_m"] for r in report["per_clip"]}
    assert all(margins[n] > 0.6 for n in collapse) and all(margins[n] < 0.3 for n in set(names) - collapse), margins


def test_ctrl_c_ends_a_run_after_its_iteration_with_a_checkpoint_that_resumes(tmp_path, monkeypatch, capsys):
    import os
    import signal

    run = tmp_path / "run"
    common = ["--clips", "walk", "--num-envs", "2", "--set", "ppo.horizon=4", "--eval-every", "0", "--quiet"]
    rollout = Trainer.rollout

    def interrupted(self):
        if self.iteration == 2:  # Ctrl-C during the third iteration's rollout
            os.kill(os.getpid(), signal.SIGINT)
        return rollout(self)

    before = signal.getsignal(signal.SIGINT)
    monkeypatch.setattr(Trainer, "rollout", interrupted)
    assert train_cli.main(["--iterations", "6", "--out", str(run), *common]) == 130
    out, err = capsys.readouterr()
    assert "Ctrl-C: stopping after this iteration" in err and "done (interrupted by Ctrl-C" in out
    assert f"--resume {run}" in out and signal.getsignal(signal.SIGINT) is before
    assert load_checkpoint(run)["iteration"] == 3
    assert [r["iteration"] for r in csv.DictReader(open(run / "progress.csv"))][-1] == "3"
    # a new run into the same folder would replace its checkpoints and mix its logs
    assert train_cli.main(["--iterations", "2", "--out", str(run), *common]) == 2
    assert f"--out {run} already holds a run" in capsys.readouterr().err

    # Ctrl-C in the last iteration: the run ends as it would have, with its final evaluation
    def last(self):
        if self.iteration == 5:
            os.kill(os.getpid(), signal.SIGINT)
        return rollout(self)

    monkeypatch.setattr(Trainer, "rollout", last)
    assert train_cli.main(["--resume", str(run), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert load_checkpoint(run)["iteration"] == 6 and "done (iteration 6)" in out
    assert "interrupted" not in out and "# continue training" not in out
    # logs of a run that died before its first checkpoint hold nothing to resume: a new run replaces them
    died = tmp_path / "died"
    died.mkdir()
    (died / "progress.csv").write_text("iteration\n0\n")
    monkeypatch.setattr(Trainer, "rollout", rollout)
    assert train_cli.main(["--iterations", "1", "--out", str(died), *common]) == 0


def test_init_from_a_weights_file_starts_a_new_run_where_the_policy_left_off(tmp_path, capsys):
    from farm_warp import export as export_cli

    first, second = tmp_path / "first", tmp_path / "second"
    common = ["--clips", "walk", "--num-envs", "2", "--set", "ppo.horizon=4", "--eval-every", "0", "--quiet"]
    assert train_cli.main(["--iterations", "2", "--out", str(first), *common]) == 0
    assert export_cli.main(["--checkpoint", str(first), "--weights", str(tmp_path / "w.pt"), "--fp32"]) == 0
    weights = load_checkpoint(tmp_path / "w.pt")
    assert (
        train_cli.main(
            [
                "--init-from",
                str(tmp_path / "w.pt"),
                "--iterations",
                "3",
                "--out",
                str(second),
                "--set",
                "policy.log_std=-3.0",
                *common,
            ]
        )
        == 0
    )
    ckpt = load_checkpoint(second)
    # the new run's exploration noise, not the one stored with the weights it started from
    assert float(weights["policy"]["log_std"][0]) == -2.0 and torch.all(ckpt["policy"]["log_std"] == -3.0)
    assert ckpt["iteration"] == 3 and ckpt["env_steps"] == weights["env_steps"] + 4 * 2
    assert ckpt["train_seconds"] > weights["train_seconds"]
    rows = list(csv.DictReader(open(second / "progress.csv")))
    assert [r["iteration"] for r in rows] == ["3"]
    assert train_cli.main(["--init-from", str(tmp_path / "w.pt"), "--resume", str(first), "--quiet"]) == 2
    # --seed reaches the new run (its noise and episodes), where it used to keep the checkpoint's
    reseeded = tmp_path / "reseeded"
    assert (
        train_cli.main(
            [
                "--init-from",
                str(tmp_path / "w.pt"),
                "--iterations",
                "3",
                "--out",
                str(reseeded),
                "--set",
                "policy.log_std=-3.0",
                "--seed",
                "1",
                *common,
            ]
        )
        == 0
    )
    other = load_checkpoint(reseeded)
    assert (checkpoint_config(ckpt).seed, checkpoint_config(other).seed) == (0, 1)
    assert checkpoint_config(other).env.seed == 1
    assert any(not torch.equal(ckpt["policy"][k], other["policy"][k]) for k in ckpt["policy"])
    # a flag the checkpoint's config would override is refused by name
    capsys.readouterr()
    assert train_cli.main(["--init-from", str(tmp_path / "w.pt"), "--preset", "paper", "--quiet"]) == 2
    assert "--preset paper would not take effect" in capsys.readouterr().err
    assert train_cli.main(["--resume", str(first), "--seed", "1", "--quiet"]) == 2
    assert "--seed 1 would not take effect" in capsys.readouterr().err
    # a start whose end is behind it is refused in one line, not run as nothing ("reward nan")
    w = str(tmp_path / "w.pt")
    assert train_cli.main(["--init-from", w, "--iterations", "2", *common]) == 2
    assert "is at iteration 2, and the run ends at iteration 2: nothing to train" in capsys.readouterr().err
    assert train_cli.main(["--resume", str(first), "--quiet"]) == 2
    assert "give --iterations above 2" in capsys.readouterr().err
    assert train_cli.main(["--init-from", w, "--iterations", "9", "--time-limit", "0.0001", *common]) == 2
    assert "nothing to train (the minutes count on from the checkpoint" in capsys.readouterr().err


def test_validation_clips_and_sampled_passes(embedded_library, tmp_path):
    """Held-out clips are evaluated beside training (val/*) but never trained on; with a sample,
    the passes between full ones play a fixed subset (eval_sample/*); the last pass is full."""
    motions = embedded_library.select(["walk", "kick", "jump", "run"])
    held_out = embedded_library.select(["punch"])
    cfg = _tiny(iterations=5)
    cfg.evaluation.every = 1
    cfg.evaluation.sample_clips = 2
    cfg.evaluation.full_every = 3
    trainer = Trainer(cfg, motions, "cpu", tmp_path, progress=False, validation=held_out)
    trainer.train()
    rows = list(csv.DictReader(open(tmp_path / "progress.csv")))
    full = [r["iteration"] for r in rows if r.get("eval/success")]
    sampled = [r["iteration"] for r in rows if r.get("eval_sample/success")]
    # the schedule's passes, then the final policy's own full pass (which changes no schedule)
    assert full == ["0", "3", "5"] and sampled == ["1", "2", "4", "5"], (full, sampled)
    assert all(r["val/success"] != "" for r in rows if r.get("eval/success"))
    assert all(float(r["time/eval_min"]) <= float(r["time/train_min"]) for r in rows[1:])
    assert trainer.env.motions.names == ["walk", "kick", "jump", "run"]  # punch is never an episode
    ckpt = load_checkpoint(tmp_path)
    assert [m["name"] for m in ckpt["validation_manifest"]] == ["punch"] and ckpt["monitor"]["passes"] == 6


def test_split_from_the_cli(tmp_path, capsys):
    from farm_warp.motion.splits import Split, write_split

    split = write_split(
        Split(["walk", "jump"], ["punch"], {"walk": "walk", "jump": "jump", "punch": "punch"}), tmp_path / "split.json"
    )
    run = tmp_path / "run"
    assert (
        train_cli.main(
            [
                "--split",
                str(split),
                "--num-envs",
                "2",
                "--iterations",
                "1",
                "--out",
                str(run),
                "--set",
                "policy.token_dim=32",
                "--quiet",
            ]
        )
        == 0
    )
    ckpt = load_checkpoint(run)
    assert [m["name"] for m in ckpt["motion_manifest"]] == ["walk", "jump"]
    assert [m["name"] for m in ckpt["validation_manifest"]] == ["punch"]
    assert "val/success" in ckpt["eval"]
    capsys.readouterr()
    assert train_cli.main(["--resume", str(run), "--iterations", "2", "--quiet"]) == 0
    mine = [line for line in capsys.readouterr().out.splitlines() if "--stage mine" in line]
    # a resumed run still mines its training clips only (with itself or, tracking little, the shipped base)
    assert mine and f"--split {split}" in mine[0]
    assert train_cli.main(["--split", str(split), "--clips", "punch", "--quiet"]) == 2
    assert "--clips names validation clips" in capsys.readouterr().err
    assert (
        evaluate_cli.main(
            [
                "--checkpoint",
                str(run),
                "--split",
                str(split),
                "--clips",
                "walk",
                "punch",
                "--out",
                str(tmp_path / "eval"),
                "--quiet",
            ]
        )
        == 0
    )
    table = (tmp_path / "eval" / "table.md").read_text()
    assert "deepmimic train" in table and "deepmimic validation" in table and "Total validation" in table


def test_checkpoints_are_written_by_time_as_well_as_by_iteration(embedded_library, tmp_path, monkeypatch):
    """checkpoint_every_min saves latest.pt once that much time has passed since the last save, so
    a kill loses at most about that much; without it, only every checkpoint_every iterations and at
    the run's end. Time is the trainer's clock, here one minute per iteration."""
    import farm_warp.training.runner as runner

    motions = embedded_library.select(["walk"])
    saved: dict[str, list[int]] = {}
    for label, minutes in (("by_time", 1.0), ("by_count", None)):
        cfg = _tiny(iterations=4)
        cfg.checkpoint_every, cfg.checkpoint_every_min, cfg.evaluation.every = 1000, minutes, 0
        trainer = Trainer(cfg, motions, "cpu", tmp_path / label, progress=False)
        clock = iter(range(10_000))
        monkeypatch.setattr(runner.time, "perf_counter", lambda clock=clock: 60.0 * next(clock))
        real_save = trainer.save
        saved[label] = []
        monkeypatch.setattr(
            trainer, "save", lambda t=trainer, s=saved[label], real=real_save: s.append(t.iteration) or real()
        )
        trainer.train()
        monkeypatch.undo()
    assert saved["by_time"] == [1, 2, 3, 4] and saved["by_count"] == [4]


def test_resume_says_where_it_continues(embedded_library, tmp_path, capsys):
    run = tmp_path / "run"
    argv = [
        "--num-envs",
        "4",
        "--iterations",
        "2",
        "--eval-every",
        "0",
        "--quiet",
        "--out",
        str(run),
        "--device",
        "cpu",
    ]
    argv += ["--clips", "walk"]
    assert train_cli.main(argv) == 0
    progress = run / "progress.csv"
    width = len(progress.read_text().splitlines()[0].split(","))
    with open(progress, "a") as f:  # a run killed after its checkpoint logged iterations 3 and 4
        f.write("3" + ",0.5" * (width - 1) + "\n" + "4" + ",0.5" * (width - 1) + "\n")
    capsys.readouterr()
    assert train_cli.main(["--resume", str(run), "--iterations", "5", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert f"resuming from {run / 'checkpoints' / 'latest.pt'}: iteration 2 of 5" in err
    assert "iterations 3-4, logged after it, run again" in err
    assert "physics mujoco_c (auto on cpu)" in err and "CPU thread" in err
    assert "--set checkpoint_every_min=none" in " ".join(train_cli.build_parser().format_help().split())


def test_a_run_from_a_gpu_checkpoint_on_a_cpu_takes_the_cpu_s_env_count(capsys):
    """FARM from a base of the `fast` preset (4096 envs) on a CPU, or --init-from it: 16 envs, said
    in a line, unless --num-envs (or --preset) names them; on a GPU the preset's count."""
    base = str(Path(__file__).resolve().parents[1] / "checkpoints" / "base_fast.pt")
    for argv, source in (
        (["--stage", "farm", "--base-checkpoint", base], "the fast preset's"),
        (["--init-from", base], "the checkpoint's"),
    ):
        args = train_cli.parse_args(argv)
        start = train_cli.resolve_start(args)
        assert train_cli.start_config(args, start, "cpu").env.num_envs == 16
        assert f"on cpu: 16 envs, not {source} 4096 (--num-envs N to choose)" in capsys.readouterr().err
        assert train_cli.start_config(args, start, "cuda").env.num_envs == 4096
        chosen = train_cli.parse_args([*argv, "--num-envs", "64"])
        assert train_cli.start_config(chosen, start, "cpu").env.num_envs == 64


def test_a_farm_run_trains_in_its_base_s_precision():
    """FARM from a bf16 base autocasts in bf16 without --bf16 (it ran in fp32 before, its update
    1.8x slower on a GPU), and from an fp32 base stays fp32 unless --bf16 is given."""
    checkpoints = Path(__file__).resolve().parents[1] / "checkpoints"
    for name, bf16 in (("base_corpus_v2.pt", True), ("base_fast.pt", False)):
        assert load_checkpoint(checkpoints / name)["config"]["ppo"]["bf16"] is bf16
        for extra, expected in (([], bf16), (["--bf16"], True)):
            args = train_cli.parse_args(["--stage", "farm", "--base-checkpoint", str(checkpoints / name), *extra])
            assert train_cli.start_config(args, train_cli.resolve_start(args), "cuda").ppo.bf16 is expected
