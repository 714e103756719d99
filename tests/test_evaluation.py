"""Evaluation: metric functions by hand, a perfectly tracked clip, comparisons, USD, the CLI's errors."""

import json

import numpy as np
import pytest
import torch
import torch_reference as torch_ref

from farm_warp import evaluate as eval_cli
from farm_warp.evaluation import metrics, report
from farm_warp.evaluation.rollout import ClipResult, evaluate_clips
from farm_warp.evaluation.usd_export import export_clip
from farm_warp.training.presets import make_config
from farm_warp.training.runner import Trainer


def _trajectory(t=6, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(t, 24, 3, generator=g)


def test_metrics_of_known_offsets():
    ref = _trajectory()
    shifted = ref + torch.tensor([0.1, 0.0, 0.0])  # a constant offset of every body
    torch.testing.assert_close(torch_ref.mpjpe_global(shifted, ref), torch.full((6,), 0.1))
    torch.testing.assert_close(torch_ref.mpjpe_local(shifted, ref), torch.zeros(6), atol=1e-6, rtol=0)
    torch.testing.assert_close(metrics.velocity_error(shifted, ref), torch.zeros(5), atol=1e-6, rtol=0)
    # only the non-root bodies offset: local error 0.1 * 23/24, global the same
    local = ref.clone()
    local[:, 1:] += torch.tensor([0.0, 0.3, 0.4])
    torch.testing.assert_close(torch_ref.mpjpe_local(local, ref), torch.full((6,), 0.5 * 23 / 24))
    # an offset growing by 2 cm per frame: velocity error 0.02 m/frame, no acceleration error
    t = torch.arange(6.0)[:, None, None]
    drift = ref + t * torch.tensor([0.0, 0.0, 0.02])
    torch.testing.assert_close(metrics.velocity_error(drift, ref), torch.full((5,), 0.02))
    torch.testing.assert_close(metrics.acceleration_error(drift, ref), torch.zeros(4), atol=1e-6, rtol=0)
    # a quadratic offset 0.5 a t^2: acceleration error a
    accel = ref + 0.5 * t**2 * torch.tensor([0.03, 0.0, 0.04])
    torch.testing.assert_close(metrics.acceleration_error(accel, ref), torch.full((4,), 0.05))
    assert metrics.relative_change(90.0, 100.0) == pytest.approx(-0.1)


def test_a_perfectly_tracked_clip_succeeds_with_zero_error(embedded_library):
    motions = embedded_library.select(["walk", "cartwheel", "backflip"])
    results = evaluate_clips(None, motions, "cpu", speed=1.0, record={"cartwheel"}, progress=False)
    for r in results:
        assert r.success and not r.fell
        assert r.mpjpe_g < 0.01 and r.mpjpe_l < 0.01 and r.max_mpjpe_g < 1e-5
        assert r.vel_error < 0.01 and r.acc_error < 0.01
        assert r.frames == round(motions.clips[motions.names.index(r.name)].duration * 30)
    trace = next(r for r in results if r.name == "cartwheel").trace
    assert trace["sim_pos"].shape == (results[1].frames + 1, 24, 3)


def test_evaluation_numbers_are_the_metrics_of_what_was_simulated(embedded_library):
    """A physical rollout (residual targets, a = 0: the humanoid drifts off the reference): each
    clip's reported numbers are the metrics module's functions applied to the recorded frames."""
    motions = embedded_library.select(["walk", "dance_a"])
    cfg = make_config("base", "small", num_envs=2)
    torch.manual_seed(0)
    from farm_warp.policy.actor_critic import ActorCritic

    policy = ActorCritic(cfg.policy, {"self": (358,), "targets": (15, 433), "terrain": (256,)}, 69)
    results = evaluate_clips(policy, motions, "cpu", record={"walk", "dance_a"}, progress=False, env_config=cfg.env)
    for r in results:
        sim, ref = torch.as_tensor(r.trace["sim_pos"][1:]), torch.as_tensor(r.trace["ref_pos"][1:])
        g, l = torch_ref.mpjpe_global(sim, ref), torch_ref.mpjpe_local(sim, ref)
        assert g.max() > 0.02, "the rollout should leave the reference"
        assert r.mpjpe_g == pytest.approx(1000 * float(g.mean()), rel=1e-5)
        assert r.mpjpe_l == pytest.approx(1000 * float(l.mean()), rel=1e-5)
        assert r.max_mpjpe_g == pytest.approx(float(g.max()), rel=1e-5)
        assert r.success == bool(g.max() <= 0.5)
        full_sim, full_ref = torch.as_tensor(r.trace["sim_pos"]), torch.as_tensor(r.trace["ref_pos"])
        assert r.vel_error == pytest.approx(1000 * float(metrics.velocity_error(full_sim, full_ref).mean()), rel=1e-4)


def test_a_clips_result_does_not_depend_on_the_env_that_plays_it(embedded_library, monkeypatch):
    """Clips stream through max_envs envs, longest first: an env that finishes its clip takes the
    next, so every env-step plays a clip while clips remain. Each clip's numbers are those of every
    clip in an env of its own, to rounding (they depend on the env slot at about 1e-7), in the
    library's order."""
    from farm_warp.evaluation.rollout import ClipEvaluator, clip_frames, eval_envs
    from farm_warp.policy.actor_critic import ActorCritic

    motions = embedded_library.select(["walk", "cartwheel", "run", "dance_a", "jump", "punch"])
    assert len(set(np.round(motions.durations, 2))) > 3, "the test needs clips of unlike length"
    cfg = make_config("base", "small", num_envs=2)
    torch.manual_seed(0)
    policy = ActorCritic(cfg.policy, {"self": (358,), "targets": (15, 433), "terrain": (256,)}, 69)
    together = ClipEvaluator(motions, "cpu", cfg.env, max_envs=6).run(policy)
    frames = clip_frames(motions, 1 / 30, 1.0)
    for envs in (4, 2):
        evaluator = ClipEvaluator(motions, "cpu", cfg.env, max_envs=envs)
        steps: list[int] = []
        real_step = evaluator.env.step
        monkeypatch.setattr(
            evaluator.env, "step", lambda a, real_step=real_step, steps=steps: steps.append(1) or real_step(a)
        )
        streamed = evaluator.run(policy)
        assert [r.name for r in streamed] == motions.names
        for a, b in zip(streamed, together, strict=True):
            assert (a.success, a.fell, a.frames, a.survived_frames) == (b.success, b.fell, b.frames, b.survived_frames)
            assert (a.max_mpjpe_g, a.mpjpe_g, a.mpjpe_l, a.vel_error, a.acc_error) == pytest.approx(
                (b.max_mpjpe_g, b.mpjpe_g, b.mpjpe_l, b.vel_error, b.acc_error), rel=1e-4
            )
        # idle env-steps only at the stream's end: fewer than one clip's worth per env
        idle = len(steps) * envs - int(frames.sum())
        assert 0 <= idle < (envs - 1) * int(frames.max()) + envs, (envs, len(steps), idle)
    assert not all(r.success for r in together), "an untrained policy should lose some clip"
    assert eval_envs(2000, "cpu") < eval_envs(2000, "cuda:0")
    assert eval_envs(6, "cuda:0") == 6 and eval_envs(100, "cpu", max_envs=4) == 4


def test_diagnostic_late_starts_and_sampled_noise(embedded_library):
    """The evaluation's rollout (play_clips) started at frame s begins on the reference state of
    frame s and plays the frames left; seeded exploration noise changes the rollout and repeats
    with its seed (what benchmarks/diagnose_failures.py builds on)."""
    from farm_warp.evaluation.rollout import ClipEvaluator, check_start_frames, clip_frames, play_clips
    from farm_warp.policy.actor_critic import ActorCritic

    motions = embedded_library.select(["walk", "dance_a"])
    cfg = make_config("base", "small", num_envs=2)
    torch.manual_seed(0)
    policy = ActorCritic(cfg.policy, {"self": (358,), "targets": (15, 433), "terrain": (256,)}, 69).eval()
    evaluator = ClipEvaluator(motions, "cpu", cfg.env)
    env, last = evaluator.env, clip_frames(motions, evaluator.env.dt, 1.0)

    def play(starts, seed=None):
        generator = None if seed is None else torch.Generator().manual_seed(seed)
        starts = check_start_frames(motions, np.asarray(starts), env.dt, 1.0)
        return play_clips(env, policy, motions, [0, 1], 1.0, {"walk"}, starts, last, generator)

    full = evaluator.run(policy, record={"walk"})
    assert [r.mpjpe_g for r in play([0, 0])] == [r.mpjpe_g for r in full]  # the evaluation's own rollout
    later = play([10, 20])
    assert [r.frames for r in later] == [full[0].frames - 10, full[1].frames - 20]
    start = later[0].trace
    np.testing.assert_allclose(start["ref_pos"][0], full[0].trace["ref_pos"][10], atol=1e-4)
    assert np.abs(start["sim_pos"][0] - start["ref_pos"][0]).max() < 1e-3
    assert later[0].mpjpe_g != pytest.approx(full[0].mpjpe_g, rel=1e-3)
    noisy, again = play([0, 0], seed=1), play([0, 0], seed=1)
    assert [r.mpjpe_g for r in noisy] == [r.mpjpe_g for r in again]
    assert all(n.mpjpe_g != pytest.approx(f.mpjpe_g, rel=1e-3) for n, f in zip(noisy, full, strict=True))
    with pytest.raises(ValueError, match="dance_a"):
        play([0, full[1].frames])
    with pytest.raises(ValueError, match="one integer frame per clip"):
        play([0])


def _result(name, dataset, success, g, l, share=None):
    return ClipResult(
        name, dataset, 30, success, False, 0.1 if success else 0.9, g, l, 1.0, 2.0, 1.0, 30 if success else 12, share
    )


def test_summaries_and_relative_changes():
    old = report.summarize(
        [
            _result("a", "d1", True, 40.0, 30.0),
            _result("b", "d1", False, 900, 800),
            _result("c", "d2", True, 50.0, 20.0),
            _result("d", "d2", False, 900, 800),
        ]
    )
    new = report.summarize(
        [
            _result("a", "d1", True, 36.0, 33.0),
            _result("b", "d1", True, 44.0, 33.0),
            _result("c", "d2", True, 45.0, 18.0),
            _result("d", "d2", False, 900, 800),
        ]
    )
    assert old["d1"]["success_rate"] == 50.0 and old["Total"]["success_rate"] == 50.0
    assert old["d1"]["mpjpe_g"] == 40.0 and old["d1"]["mpjpe_g_all"] == 470.0  # successful clips only, and all
    rel = report.comparison(new, old)
    assert rel["d1"]["success_rate"] == pytest.approx(1.0)  # 50% -> 100%
    assert rel["d1"]["mpjpe_g"] == pytest.approx((40.0 - 40.0) / 40.0)
    assert rel["d2"]["mpjpe_g"] == pytest.approx(-0.1)
    assert rel["d1"]["failure_rate_reduction"] == pytest.approx(1.0)
    assert rel["Total"]["failure_rate_reduction"] == pytest.approx((50 - 25) / 50)
    table = report.comparison_table("new", "old", new, old)
    assert "45.0 (-10.0%)" in table and "50.0%" in table
    md = report.markdown_table({"old": old, "new": new}, speed=1.25)
    assert md.splitlines()[2].startswith("| Method | d1 Succ") and "| new | 100.0 | 40.0 | 33.0 |" in md


def test_the_per_clip_csv_reads_back_as_it_was_written(tmp_path):
    results = [
        ClipResult(
            "a", "d1", 90, True, False, 0.31, 40.25, 30.5, 2.125, 1.5, 1.2345, 90, [0.25, 0.5, 0.25], clip_frames=91
        ),
        ClipResult("b", "d2", 60, False, True, 0.9, 900.0, 800.0, 9.0, 8.0, 2.5, 17, clip_frames=61),
    ]
    path = tmp_path / "clips_x.csv"
    report.write_clip_csv(results, path)
    back = report.read_clip_csv(path)
    assert back == results  # every field the CSV holds, at the precision it writes
    assert report.summarize_group(back) == report.summarize_group(results)
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0], lines[1], lines[2].replace(",1,", ",yes,", 1)]) + "\n")
    with pytest.raises(ValueError, match=r"clips_x.csv: line 3: .*'yes', not 0 or 1"):
        report.read_clip_csv(path)
    path.write_text("\n".join([lines[0], lines[1].replace(",40.25,", ",nan,", 1)]) + "\n")
    with pytest.raises(ValueError, match=r"clips_x.csv: line 2: clip 'a' succeeded with a non-finite MPJPE"):
        report.read_clip_csv(path)
    path.write_text("clip,success\na,1\n")
    with pytest.raises(ValueError, match="clips_x.csv: not an evaluation's per-clip CSV"):
        report.read_clip_csv(path)


def test_usd_stage_has_the_prims_the_time_range_and_moving_transforms(embedded_library, tmp_path):
    from pxr import Usd, UsdGeom

    motions = embedded_library.select(["cartwheel"])
    (result,) = evaluate_clips(None, motions, "cpu", record={"cartwheel"}, progress=False)
    path = export_clip(result, tmp_path / "cartwheel.usda")
    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetTimeCodesPerSecond() == 30
    assert stage.GetStartTimeCode() == 0 and stage.GetEndTimeCode() == result.frames
    for root in ("/World/Simulated", "/World/Reference"):
        for body in ("Pelvis", "L_Hand", "R_Toe"):
            assert stage.GetPrimAtPath(f"{root}/{body}").IsValid()
    assert stage.GetPrimAtPath("/World/Simulated/L_Hip/capsule/geom").IsA(UsdGeom.Capsule)
    hand = UsdGeom.Xformable(stage.GetPrimAtPath("/World/Simulated/L_Hand"))
    a = np.array(hand.ComputeLocalToWorldTransform(0).ExtractTranslation())
    b = np.array(hand.ComputeLocalToWorldTransform(result.frames // 2).ExtractTranslation())
    assert np.linalg.norm(a - b) > 0.2, "a cartwheel moves the hands"
    ghost = UsdGeom.Gprim(stage.GetPrimAtPath("/World/Reference/Pelvis/box"))
    assert ghost.GetDisplayOpacityAttr().Get()[0] == pytest.approx(0.3)


@pytest.fixture(scope="module")
def tiny_checkpoint(embedded_library, tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    cfg = make_config("base", "small", num_envs=2, iterations=1)
    cfg.ppo.horizon = 4
    Trainer(cfg, embedded_library.select(["walk"]), "cpu", out, progress=False).train()
    return out


def test_evaluate_cli_writes_tables_plots_and_usd(tiny_checkpoint, embedded_library, tmp_path, capsys):
    out = tmp_path / "eval"
    code = eval_cli.main(
        [
            "--checkpoint",
            str(tiny_checkpoint),
            "--checkpoint",
            str(tiny_checkpoint),
            "--motions",
            "embedded",
            "--out",
            str(out),
            "--plot-clips",
            "walk",
            "--export-usd",
            str(tmp_path / "usd"),
            "--video",
            str(tmp_path / "video"),
            "--quiet",
            "--speed",
            "1.25",
        ]
    )
    assert code == 0
    name = tiny_checkpoint.name

    def no_nan(constant):
        pytest.fail(f"summary.json holds {constant}: not valid JSON")

    summary = json.loads((out / "summary.json").read_text(), parse_constant=no_nan)
    assert summary["speed"] == 1.25 and set(summary["results"]) == {name, f"{name}_1"}
    assert summary["results"][name]["Total"]["clips"] == 15
    assert (out / "table.md").exists() and (out / "compare.md").exists()
    assert len((out / f"clips_{name}.csv").read_text().splitlines()) == 16
    assert (out / "plots" / "reference_joint_speeds.png").exists() and (
        out / "plots" / f"mpjpe_{name}_walk.png"
    ).exists()
    assert (tmp_path / "usd" / f"{name}_walk.usda").exists()
    from PIL import Image

    with Image.open(tmp_path / "video" / f"{name}_walk.gif") as gif:  # every 2nd frame, 1 + frames recorded
        header = open(out / f"clips_{name}.csv").readline().strip().split(",")
        walk = next(r for r in report_rows(out / f"clips_{name}.csv") if r[0] == "walk")
        assert gif.n_frames == (int(walk[header.index("steps")]) + 2) // 2 and gif.size[0] > 200
    survived, frames = int(walk[header.index("survived_steps")]), int(walk[header.index("steps")])
    # the clip's stored frames, as import and inspect count them (at 1.25x, not the steps + 1)
    walk_frames = embedded_library.clips[embedded_library.names.index("walk")].num_frames
    assert int(walk[header.index("clip_frames")]) == walk_frames != frames + 1
    success = walk[header.index("success")] == "1"
    assert 0 <= survived <= frames and (survived == frames) == success, (survived, frames, success)
    # the untrained policy fails every clip: the MPJPE over successful clips is null, the all-clip one is there
    total = summary["results"][name]["Total"]
    assert total["success_rate"] == 0, "the untrained checkpoint should fail every clip, the case checked here"
    assert total["mpjpe_g"] is None and total["mpjpe_g_all"] > 0
    table = (out / "table.md").read_text()
    assert "MPJPE_g all" in table and "failed / fell" in table
    # same policy twice: no change anywhere
    (comparison,) = summary["comparisons"]
    rel = comparison["relative"]["Total"]
    assert {"mpjpe_g_all", "mpjpe_l_all"} <= set(rel), rel
    assert all(v == 0 or v is None for v in rel.values())


def report_rows(path):
    import csv

    return list(csv.reader(open(path)))[1:]


def test_data_play_renders_a_reference_clip(tmp_path, capsys):
    from PIL import Image

    from farm_warp import data as data_cli

    assert data_cli.main(["play", "run", "--out", str(tmp_path / "run.gif"), "--quiet"]) == 0
    printed = capsys.readouterr().out
    with Image.open(tmp_path / "run.gif") as gif:
        assert gif.n_frames >= 10
        assert f"{gif.n_frames} frames" in printed, printed  # what it says is what the GIF holds
    assert data_cli.main(["play", "rnu", "--quiet"]) == 2
    assert "'rnu' (did you mean 'run'?)" in capsys.readouterr().err


def test_evaluate_cli_bad_input_names_it_and_overwrites_nothing(tiny_checkpoint, tmp_path, capsys):
    out = tmp_path / "eval"
    out.mkdir()
    (out / "table.md").write_text("previous results")
    empty = tmp_path / "empty"
    empty.mkdir()
    assert (
        eval_cli.main(["--checkpoint", str(tiny_checkpoint), "--motions", str(empty), "--out", str(out), "--quiet"])
        == 2
    )
    assert "contains no motion files (AMASS .npz" in capsys.readouterr().err
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    assert eval_cli.main(["--checkpoint", str(junk), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "junk.pt: is not a torch file" in err and len(err.strip().splitlines()) == 1
    motion = tmp_path / "motion.npz"
    np.savez(motion, poses=np.zeros((3, 72)))
    assert eval_cli.main(["--checkpoint", str(motion), "--out", str(out), "--quiet"]) == 2
    assert "motion.npz: is a numpy .npz archive" in capsys.readouterr().err
    ckpt = torch.load(tiny_checkpoint / "checkpoints" / "latest.pt", weights_only=True)
    ckpt["obs_shapes"]["targets"] = [10, 433]  # trained with another number of target frames
    bad = tmp_path / "mismatch.pt"
    torch.save(ckpt, bad)
    assert eval_cli.main(["--checkpoint", str(bad), "--out", str(out), "--quiet"]) == 2
    assert "mismatch.pt" in capsys.readouterr().err
    for flags, message in (
        (["--clips", "wlak"], "--clips: clips not in the motions: 'wlak' (did you mean 'walk'?); it has 15 clips"),
        (["--skip-clips", "wlak"], "--skip-clips: clips not in the motions: 'wlak' (did you mean 'walk'?)"),
        (["--clips", "walk", "--skip-clips", "walk"], "leave no clip"),
    ):
        assert eval_cli.main(["--checkpoint", str(tiny_checkpoint), "--out", str(out), "--quiet", *flags]) == 2
        assert message in capsys.readouterr().err
    assert (out / "table.md").read_text() == "previous results"


def test_evaluate_cli_clip_selection(tiny_checkpoint, tmp_path):
    mined = tmp_path / "mined_clips.json"
    mined.write_text(json.dumps({"clips": ["run", "jump"]}))
    out = tmp_path / "eval"
    assert (
        eval_cli.main(
            [
                "--checkpoint",
                str(tiny_checkpoint),
                "--clips",
                "walk",
                str(mined),
                "--skip-clips",
                "jump",
                "--out",
                str(out),
                "--quiet",
                "--plot-clips",
            ]
        )
        == 0
    )
    rows = report_rows(out / f"clips_{tiny_checkpoint.name}.csv")
    assert [r[0] for r in rows] == ["walk", "run"]


def test_expert_usage_against_speed(tmp_path):
    from farm_warp.evaluation import plots

    def clip(speed, share):
        return ClipResult("c", "d", 30, True, False, 0.1, 50.0, 30.0, 1.0, 2.0, speed, 30, share)

    rising = [clip(1.0, [0.8, 0.2, 0.0]), clip(2.0, [0.4, 0.4, 0.2]), clip(3.0, [0.1, 0.3, 0.6])]
    assert plots.mean_route(rising[2]) == pytest.approx(1.5)
    assert plots.spearman(np.array([1.0, 2, 3]), np.array([0.2, 0.8, 1.5])) == pytest.approx(1.0)
    assert plots.spearman(np.array([1.0, 2, 3]), np.array([1.5, 0.8, 0.2])) == pytest.approx(-1.0)
    assert plots.spearman(np.array([1.0, 2, 3, 4]), np.array([1.0, 1, 2, 2])) == pytest.approx(0.894427, abs=1e-5)
    assert plots.spearman(np.array([1.0, 2, 3]), np.ones(3)) == 0.0
    assert plots.expert_usage_vs_speed(rising, tmp_path / "usage.png").stat().st_size > 1000
    assert plots.expert_usage_vs_speed([clip(1.0, None)], tmp_path / "none.png") is None


def test_the_shipped_base_tracker_loads_and_tracks_a_clip(tmp_path):
    """checkpoints/base_fast.pt is what the README's first evaluation runs: it must load with this
    code and still track the embedded walk (on CPU: 103 mm mean and 0.15 m at most on one machine,
    120 mm and 0.25 m on another: a deterministic rollout changes with the CPU)."""
    from pathlib import Path

    shipped = Path(__file__).resolve().parent.parent / "checkpoints" / "base_fast.pt"
    out = tmp_path / "eval"
    assert (
        eval_cli.main(["--checkpoint", str(shipped), "--clips", "walk", "--out", str(out), "--quiet", "--plot-clips"])
        == 0
    )
    total = json.loads((out / "summary.json").read_text())["results"]["base_fast"]["Total"]
    assert total["success_rate"] == 100.0 and total["mpjpe_g"] < 150, total


@pytest.mark.parametrize("name", ["base_corpus.pt", "base_corpus_v2.pt", "farm_corpus.pt"])
def test_each_committed_corpus_actor_loads_alone_and_tracks_a_clip(tmp_path, name):
    """The README's corpus checkpoints are actors without their critics (those stay out of git):
    each must load alone, a copy with no critic file beside it, and track the embedded walk."""
    import shutil
    from pathlib import Path

    actor = tmp_path / name
    shutil.copy(Path(__file__).resolve().parent.parent / "checkpoints" / name, actor)
    out = tmp_path / "eval"
    argv = ["--checkpoint", str(actor), "--motions", "embedded", "--clips", "walk", "--out", str(out), "--quiet"]
    assert eval_cli.main(argv) == 0
    total = json.loads((out / "summary.json").read_text())["results"][actor.stem]["Total"]
    assert total["success_rate"] == 100.0 and total["mpjpe_g"] < 150, total


def test_evaluate_never_overwrites_an_earlier_evaluation_by_default(tmp_path):
    from farm_warp.evaluate import unused_dir

    assert unused_dir(tmp_path / "eval") == tmp_path / "eval"
    (tmp_path / "eval").mkdir()
    assert unused_dir(tmp_path / "eval") == tmp_path / "eval"  # empty: used
    (tmp_path / "eval" / "table.md").write_text("x")
    assert unused_dir(tmp_path / "eval") == tmp_path / "eval-2"


def test_learning_curves_draw_validation_beside_training(tmp_path, monkeypatch):
    """A run with val/* columns gets a dashed validation line of its own colour next to its
    training line; a run without them gets none; rows without an evaluation are skipped."""
    from farm_warp.evaluation import plots

    header = "iteration,time/train_min,env_steps,eval/success,eval/mpjpe_g_all_mm,val/success,val/mpjpe_g_all_mm\n"
    (tmp_path / "a.csv").write_text(header + "0,0.0,0,0.1,900,0.05,950\n1,0.5,1000,,,,\n2,1.0,2000,0.4,400,0.3,500\n")
    (tmp_path / "b.csv").write_text(header.split(",val/")[0] + "\n0,0,0,0.2,800\n")
    drawn = {}

    def keep(fig, path):
        drawn["fig"] = fig
        return path

    monkeypatch.setattr(plots, "_save", keep)
    assert plots.learning_curves({"a": tmp_path / "a.csv", "b": tmp_path / "b.csv"}, tmp_path / "c.png")
    lines = drawn["fig"].axes[0].get_lines()  # success against minutes
    assert [line.get_label() for line in lines] == ["a", "a (validation)", "b"]
    assert lines[1].get_linestyle() == "--" and lines[1].get_color() == lines[0].get_color()
    np.testing.assert_allclose(lines[1].get_ydata(), [5.0, 30.0])
    (tmp_path / "e.csv").write_text(header)
    assert plots.learning_curves({"e": tmp_path / "e.csv"}, tmp_path / "e.png") is None
