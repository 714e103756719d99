"""Export: weights-only checkpoints, and the ONNX actor matching torch's deterministic actions."""

import dataclasses
import json

import numpy as np
import pytest
import torch

from farm_warp import export as export_cli
from farm_warp.policy.actor_critic import ActorCritic
from farm_warp.policy.files import (
    CheckpointError,
    base_fingerprint,
    check_pair,
    load_checkpoint,
    policy_from_checkpoint,
    require_critic,
    save_weights,
)
from farm_warp.policy.onnx_export import export_onnx
from farm_warp.training.checkpoint import Start
from farm_warp.training.presets import PRESETS, make_config
from farm_warp.training.runner import Trainer

SHAPES = {"self": (358,), "targets": (15, 433), "terrain": (256,)}


def _obs(n, seed):
    g = torch.Generator().manual_seed(seed)
    return {k: torch.randn(n, *s, generator=g) * 2 + 0.5 for k, s in SHAPES.items()}


def _trained_looking(moe: bool, execution: str = "dense") -> ActorCritic:
    """A policy whose normalisers and experts are not at their initial values (those would hide
    a normalisation left out, or experts that never run)."""
    torch.manual_seed(0)
    cfg = PRESETS["small"]("base").policy
    if moe:
        cfg = dataclasses.replace(cfg, kind="residual_moe", moe=dataclasses.replace(cfg.moe, execution=execution))
    policy = ActorCritic(cfg, SHAPES, 69).eval()
    policy.update_normalizers(_obs(64, 1))
    if moe:
        with torch.no_grad():
            for expert in policy.actor.experts:
                expert.proj.weight.normal_(0, 0.3)
            policy.actor.router[-1].weight.normal_(0, 2.0)
    return policy


def _run_onnx(path, obs):
    ort = pytest.importorskip("onnxruntime", reason="onnxruntime (in the test extras) runs the exported model")
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return session.run(None, {k: v.numpy() for k, v in obs.items()})


@pytest.mark.parametrize(
    "moe, execution", [(False, "dense"), (True, "dense"), (True, "stacked")], ids=["base", "farm", "farm-stacked"]
)
def test_onnx_actor_matches_torch_deterministic_actions(tmp_path, moe, execution):
    policy = _trained_looking(moe, execution)
    path = export_onnx(policy, tmp_path / "policy.onnx", {"note": "test"})
    for n, seed in ((3, 2), (17, 3)):  # the batch dimension is dynamic
        obs = _obs(n, seed)
        expected, _, _, aux = policy.act(obs, deterministic=True)
        outputs = _run_onnx(path, obs)
        np.testing.assert_allclose(outputs[0], expected.numpy(), atol=1e-5, rtol=0)
        if moe:
            active = aux["active_experts"].numpy()
            assert np.array_equal(outputs[1], active)
            assert len(set(active.tolist())) > 1, "the test batch should exercise several expert counts"


def test_export_cli_weights_and_onnx(embedded_library, tmp_path, capsys):
    cfg = make_config("base", "small", num_envs=2, iterations=1)
    cfg.ppo.horizon = 4
    cfg.evaluation.every = 0
    run = tmp_path / "run"
    Trainer(cfg, embedded_library.select(["walk"]), "cpu", run, progress=False).train()
    weights, onnx_path = tmp_path / "w.pt", tmp_path / "p.onnx"
    assert export_cli.main(["--checkpoint", str(run), "--weights", str(weights), "--onnx", str(onnx_path)]) == 0
    full, small = load_checkpoint(run), load_checkpoint(weights)
    assert small["weights_only"] and "ppo" not in small and "ranks" not in small
    assert weights.stat().st_size < 0.5 * (run / "checkpoints" / "latest.pt").stat().st_size
    a, b = policy_from_checkpoint(full, "cpu"), policy_from_checkpoint(small, "cpu")
    obs = _obs(4, 5)
    torch.testing.assert_close(
        a.act(obs, deterministic=True)[0], b.act(obs, deterministic=True)[0], atol=2e-3, rtol=0
    )  # float16 weights
    import onnx

    meta = json.loads({p.key: p.value for p in onnx.load(str(onnx_path)).metadata_props}["farm_warp"])
    assert meta["residual_actions"] is True and meta["action_scale"] == 1.0 and len(meta["kp"]) == 69
    # a weights file over the run's own training checkpoint would end its --resume; names say the format
    latest = run / "checkpoints" / "latest.pt"
    capsys.readouterr()
    assert export_cli.main(["--checkpoint", str(run), "--weights", str(latest)]) == 2
    assert "a training checkpoint (iteration 1) is there" in capsys.readouterr().err
    assert not load_checkpoint(latest).get("weights_only")
    for flag, name in (("--weights", "w.onnx"), ("--onnx", "p.pt")):
        with pytest.raises(SystemExit):
            export_cli.main(["--checkpoint", str(run), flag, str(tmp_path / name)])
        assert f"{flag} {tmp_path / name}: the file name must end in" in capsys.readouterr().err
    with pytest.raises(CheckpointError, match="weights only"):
        Start.resume(small)  # refused before a run builds anything
    with pytest.raises(CheckpointError, match="weights only"):  # and by the Trainer, however it is started
        walk = embedded_library.select(["walk"])
        Trainer(cfg, walk, "cpu", tmp_path / "again", start=Start("resume", small), progress=False)

    # the critic kept apart: two files that load as the one policy, and never one without the other
    apart = tmp_path / "apart" / "w.pt"
    assert export_cli.main(["--checkpoint", str(run), "--weights", str(apart), "--critic-apart"]) == 0
    head = torch.load(apart, weights_only=True)
    assert not any(k.startswith("critic.") for k in head["policy"]) and head["critic_file"] == "w_critic.pt"
    joined = load_checkpoint(apart)
    assert joined["policy"].keys() == small["policy"].keys()
    assert all(torch.equal(joined["policy"][k], v) for k, v in small["policy"].items())
    policy_from_checkpoint(joined, "cpu")  # strict: every key back
    critic = apart.with_name("w_critic.pt")
    joined_critic = critic.read_bytes()
    other = tmp_path / "other" / "w.pt"  # another export's critic does not pair with these weights
    moved = {k: v + 1e-2 if v.is_floating_point() else v for k, v in full["policy"].items()}
    save_weights({**full, "policy": moved}, other, critic_apart=True)
    critic.write_bytes(other.with_name("w_critic.pt").read_bytes())
    with pytest.raises(CheckpointError, match="critic of other weights") as e:
        load_checkpoint(apart)
    assert "renamed" not in str(e.value)
    # a renamed actor still names w_critic.pt, here another export's: it is the actor alone, and what
    # needs its critic says how to mend it; beside its own critic under the new name it is whole again
    renamed = apart.with_name("mine.pt")
    renamed.write_bytes(apart.read_bytes())
    mine = load_checkpoint(renamed)
    assert mine["critic_missing"] == "w_critic.pt"
    assert mine["policy"].keys() == head["policy"].keys()
    with pytest.raises(
        CheckpointError, match="mine.pt was exported beside w_critic.pt and renamed since.*--init-from needs"
    ):
        require_critic(mine, "--init-from")
    assert export_cli.main(["--checkpoint", str(renamed), "--weights", str(tmp_path / "again.pt")]) == 2
    assert "export it again under its new name" in capsys.readouterr().err
    apart.with_name("mine_critic.pt").write_bytes(joined_critic)
    whole = load_checkpoint(renamed)
    assert "critic_missing" not in whole and whole["policy"].keys() == small["policy"].keys()
    for f in (renamed, apart.with_name("mine_critic.pt")):
        f.unlink()
    critic.unlink()
    capsys.readouterr()
    # the actor alone: it evaluates, exports ONNX and starts FARM; what trains the whole policy refuses
    alone = load_checkpoint(apart)
    assert alone["critic_missing"] == "w_critic.pt"
    torch.testing.assert_close(
        policy_from_checkpoint(alone, "cpu").act(obs, deterministic=True)[0],
        policy_from_checkpoint(joined, "cpu").act(obs, deterministic=True)[0],
        atol=0,
        rtol=0,
    )
    assert check_pair(alone, {"base_fingerprint": base_fingerprint(joined["policy"])}) is None
    assert export_cli.main(["--checkpoint", str(apart), "--onnx", str(tmp_path / "alone.onnx")]) == 0
    assert export_cli.main(["--checkpoint", str(apart), "--weights", str(tmp_path / "again.pt")]) == 2
    assert "w_critic.pt, which is missing beside it; --weights needs its critic" in capsys.readouterr().err
    with pytest.raises(CheckpointError, match="w_critic.pt, which is missing beside it; --init-from needs its critic"):
        Trainer(cfg, embedded_library.select(["walk"]), "cpu", tmp_path / "init", start=Start.init_from(alone))
    farm_cfg = make_config("farm", "small", num_envs=2, iterations=1)
    with pytest.warns(UserWarning, match="the critic starts from new weights"):
        farm = Trainer(
            farm_cfg, embedded_library.select(["walk"]), "cpu", tmp_path / "farm", start=Start.fine_tune(alone)
        )
    state = farm.policy.state_dict()
    base_actor = farm.policy.actor.base_module().state_dict()
    assert all(
        torch.equal(base_actor[k[len("actor.") :]].half(), v)
        for k, v in alone["policy"].items()
        if k.startswith("actor.")
    )
    assert not any(
        torch.equal(state[k], v) for k, v in small["policy"].items() if k.startswith("critic.") and v.dim() > 1
    )
    assert farm.base_fingerprint == base_fingerprint(joined["policy"])
    # a FARM run's exported pair continues it in a new run (--init-from), its base recorded again
    farm_cfg.evaluation.every, farm_cfg.ppo.horizon = 0, 4
    farm.train()
    pair = tmp_path / "farm_w.pt"
    assert export_cli.main(["--checkpoint", str(tmp_path / "farm"), "--weights", str(pair), "--critic-apart"]) == 0
    trained = load_checkpoint(pair)
    walk = embedded_library.select(["walk"])
    more = Trainer(farm_cfg, walk, "cpu", tmp_path / "farm2", start=Start.init_from(trained), progress=False)
    assert more.base_fingerprint == farm.base_fingerprint and more.iteration == 1
    assert all(
        torch.equal(more.policy.state_dict()[k], v.to(more.policy.state_dict()[k].dtype))
        for k, v in trained["policy"].items()
    )
    other = dataclasses.replace(
        farm_cfg,
        policy=dataclasses.replace(farm_cfg.policy, moe=dataclasses.replace(farm_cfg.policy.moe, variant="no_sar")),
    )
    with pytest.raises(CheckpointError, match="is FARM variant 'res_moe', and this run trains 'no_sar'"):
        Trainer(other, walk, "cpu", tmp_path / "farm3", start=Start.init_from(trained), progress=False)
    with pytest.raises(CheckpointError, match="is not a FARM run's policy"):
        Trainer(farm_cfg, walk, "cpu", tmp_path / "farm4", start=Start.init_from(joined), progress=False)
    with pytest.raises(SystemExit):
        export_cli.main(["--checkpoint", str(run), "--onnx", str(onnx_path), "--critic-apart"])
    assert "--critic-apart splits a --weights file" in capsys.readouterr().err
    assert export_cli.main(["--checkpoint", str(tmp_path / "missing.pt"), "--onnx", str(onnx_path)]) == 2
    assert "no such checkpoint" in capsys.readouterr().err


def test_export_averages_checkpoints_of_one_run_and_refuses_other_architectures(embedded_library, tmp_path, capsys):
    walk = embedded_library.select(["walk"])
    cfg = make_config("base", "small", num_envs=2, iterations=2)
    cfg.ppo.horizon, cfg.evaluation.every = 4, 0
    cfg.checkpoint_every, cfg.keep_checkpoints = 1, True
    run = tmp_path / "run"
    Trainer(cfg, walk, "cpu", run, progress=False).train()
    first, second = (run / "checkpoints" / f"iter_{i:06d}.pt" for i in (1, 2))
    out = tmp_path / "mean.pt"
    assert (
        export_cli.main(["--checkpoint", str(first), "--checkpoint", str(second), "--weights", str(out), "--fp32"]) == 0
    )
    assert "the mean of iterations 1, 2" in capsys.readouterr().out
    a, b, mean = load_checkpoint(first), load_checkpoint(second), load_checkpoint(out)
    assert mean["weights_only"] and mean["iteration"] == 2 and "eval" not in mean
    assert [s["iteration"] for s in mean["averaged_from"]] == [1, 2]
    moved = 0
    for k, v in mean["policy"].items():
        if v.is_floating_point():
            torch.testing.assert_close(v, ((a["policy"][k].double() + b["policy"][k].double()) / 2).to(v.dtype))
            assert v.dtype == a["policy"][k].dtype  # float32 weights, float64 normaliser counts
            moved += int(not torch.equal(a["policy"][k], b["policy"][k]))
        else:
            assert torch.equal(v, b["policy"][k])
    assert moved > 10, "the two iterates should differ, or the mean tests nothing"
    policy_from_checkpoint(mean, "cpu")  # loads strictly: evaluate and --base-checkpoint take it

    other = make_config("base", "small", num_envs=2, iterations=1)
    other.ppo.horizon, other.evaluation.every = 4, 0
    other.policy.output_hidden = (32,)
    Trainer(other, walk, "cpu", tmp_path / "wide", progress=False).train()
    assert (
        export_cli.main(
            ["--checkpoint", str(second), "--checkpoint", str(tmp_path / "wide"), "--weights", str(tmp_path / "bad.pt")]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "latest.pt" in err and "policy config differs" in err
    assert not (tmp_path / "bad.pt").exists()


def test_export_help_names_the_checkpoints_as_they_are_on_disk(capsys):
    from farm_warp import export as export_cli

    with pytest.raises(SystemExit):
        export_cli.main(["--help"])
    text = capsys.readouterr().out
    assert "iter_000400.pt" in text and "iter_400" not in text
    assert not any(line.rstrip().endswith("--checkpoint") for line in text.splitlines())


def test_onnxruntime_leaves_no_files_outside_the_caches(tmp_path):
    """With ORT_DISABLE_TELEMETRY (conftest, the README's snippet), importing onnxruntime and
    running a session writes nothing under the home folder's .cache (it otherwise writes a device
    id and a telemetry database under ~/.cache/Microsoft)."""
    import os
    import subprocess
    import sys

    pytest.importorskip("onnxruntime", reason="onnxruntime (in the test extras) runs the exported model")
    home = tmp_path / "home"
    home.mkdir()
    code = (
        "import onnxruntime, onnx\n"
        "from onnx import helper, TensorProto\n"
        "x = helper.make_tensor_value_info('x', TensorProto.FLOAT, [1])\n"
        "y = helper.make_tensor_value_info('y', TensorProto.FLOAT, [1])\n"
        "g = helper.make_graph([helper.make_node('Identity', ['x'], ['y'])], 'g', [x], [y])\n"
        "m = helper.make_model(g, opset_imports=[helper.make_opsetid('', 13)]); m.ir_version = 9\n"
        "onnxruntime.InferenceSession(m.SerializeToString(), providers=['CPUExecutionProvider'])\n"
    )
    env = {**os.environ, "HOME": str(home)}
    env.pop("XDG_CACHE_HOME", None)
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=120)
    assert not any(home.rglob("*")), sorted(str(p) for p in home.rglob("*"))
