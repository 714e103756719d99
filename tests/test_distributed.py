"""Data-parallel training with two gloo processes on CPU (launched with torchrun)."""

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch

HELPER = Path(__file__).parent / "helpers" / "distributed_worker.py"
sys.path.insert(0, str(HELPER.parent))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _torchrun(mode: str, out: Path, timeout: int = 300) -> subprocess.CompletedProcess:
    out.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc-per-node",
        "2",
        "--master-addr",
        "127.0.0.1",
        "--master-port",
        str(_free_port()),
        str(HELPER),
        mode,
        str(out),
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_ranks_keep_identical_parameters_through_training(tmp_path, embedded_library):
    run = _torchrun("train", tmp_path)
    assert run.returncode == 0, run.stderr[-3000:]
    r0 = torch.load(tmp_path / "rank0.pt", weights_only=True)
    r1 = torch.load(tmp_path / "rank1.pt", weights_only=True)
    assert _same(r0, r1), "the ranks' networks (and normalisers) diverged"
    # the ranks simulated different episodes
    assert not torch.equal(torch.load(tmp_path / "obs0.pt"), torch.load(tmp_path / "obs1.pt"))
    # rank 0 alone wrote logs and a checkpoint holding both ranks' env states
    from farm_warp.policy.files import load_checkpoint
    from farm_warp.training.checkpoint import Start

    ckpt = load_checkpoint(tmp_path)
    assert ckpt["iteration"] == 3 and len(ckpt["ranks"]) == 2
    assert ckpt["env_steps"] == 3 * 8 * 2 * 2
    lines = (tmp_path / "progress.csv").read_text().splitlines()
    assert len(lines) == 5 and lines[1].startswith("0,")  # header, the untrained policy's evaluation, 3 iterations
    # any number of processes can resume it: here one
    from farm_warp.training.runner import Trainer

    cfg = __import__("farm_warp.training.checkpoint", fromlist=["checkpoint_config"]).checkpoint_config(ckpt)
    cfg.iterations = 4
    with pytest.warns(UserWarning, match="saved by 2 processes, resumed by 1"):
        t = Trainer(
            cfg, embedded_library.select(["walk", "run"]), "cpu", tmp_path, start=Start.resume(ckpt), progress=False
        )
    t.train()
    assert t.iteration == 4


def test_a_data_parallel_update_equals_the_single_process_update_on_the_whole_batch(tmp_path):
    """Two ranks with 4 envs each, full-batch minibatches: gradient averaging and the global
    advantage and normaliser statistics give the gradients of the single-process update on all
    8 envs (to float rounding; Adam's step then amplifies rounding on near-zero gradients)."""
    run = _torchrun("update", tmp_path)
    assert run.returncode == 0, run.stderr[-3000:]
    from distributed_worker import fixed_batch, update

    from farm_warp.utils.distributed import Dist

    policy, storage, last = fixed_batch(8)
    single, grads = update(policy, storage, last, Dist())
    r0 = torch.load(tmp_path / "rank0.pt", weights_only=True)
    assert _same(r0, torch.load(tmp_path / "rank1.pt", weights_only=True))
    g0 = torch.load(tmp_path / "grads0.pt", weights_only=True)
    assert _same(g0, torch.load(tmp_path / "grads1.pt", weights_only=True))
    assert g0.keys() == grads.keys()
    for k, g in grads.items():
        scale = g.abs().max().clamp_min(1e-12)
        assert (g0[k] - g).abs().max() <= 1e-4 * scale, f"averaged gradient of {k} differs from the full batch's"
    for k in ("obs_norm.self.mean", "obs_norm.targets.var", "value_norm.mean", "value_norm.var"):
        torch.testing.assert_close(r0[k], single.state_dict()[k], rtol=1e-5, atol=1e-6)
    # the parameters moved together (Adam's first steps are lr-sized; rounding flips a few tiny ones)
    moved = [(r0[k] - v).abs().max() / 2e-3 for k, v in single.state_dict().items() if v.is_floating_point()]
    assert max(moved) < 0.5


def test_an_error_in_one_rank_stops_every_rank_with_its_message(tmp_path):
    run = _torchrun("fail", tmp_path, timeout=300)
    assert run.returncode != 0
    assert "rank 1: motions unreadable on this rank" in run.stderr
    assert not (tmp_path / "checkpoints" / "latest.pt").exists()
