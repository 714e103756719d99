"""What every command line shares: no abbreviated flags, early checks of paths and devices, and
commands that work from any folder."""

import subprocess
import sys
from pathlib import Path

import pytest

from farm_warp import data as data_cli
from farm_warp import evaluate as evaluate_cli
from farm_warp import export as export_cli
from farm_warp import train as train_cli

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    "parser,argv,flag",
    [
        (train_cli.build_parser, ["--num-env", "8"], "--num-env"),  # not --num-envs
        (evaluate_cli.build_parser, ["--checkpoint", "x.pt", "--max-env", "4"], "--max-env"),  # not --max-envs
        (export_cli.build_parser, ["--checkpoint", "x.pt", "--weight", "w.pt"], "--weight"),
        (data_cli.build_parser, ["inspect", "embedded", "--che"], "--che"),
    ],
)
def test_abbreviated_flags_are_refused(parser, argv, flag, capsys):
    with pytest.raises(SystemExit) as e:
        parser().parse_args(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert f"unrecognized arguments: {flag}" in err and len(err.strip().splitlines()) == 1


def test_bad_paths_and_devices_are_named_before_the_simulator_loads():
    """A missing checkpoint, motion source or split, or a malformed device: one line, exit 2,
    before Newton and MuJoCo Warp load (with Warp's start-up, most of the wait)."""
    cases = [
        ("train", ["--resume", "nowhere/run"], "nowhere/run: no such checkpoint (--resume)"),
        ("train", ["--motions", "nowhere.npz"], "nowhere.npz: no such file or folder"),
        ("train", ["--split", "nowhere.json"], "--split nowhere.json: no such file"),
        ("train", ["--device", "gpu0"], "unknown device 'gpu0'"),
        ("evaluate", ["--checkpoint", "missing.pt"], "missing.pt: no such checkpoint (--checkpoint)"),
        ("data", ["import", "nowhere", "--out", "x.npz"], "nowhere: no such file or folder"),
    ]
    from farm_warp.utils.cli import cuda_device_count

    if cuda_device_count() == 0:  # asked of the driver: refused as fast as the others
        cases.append(("train", ["--device", "cuda"], "device 'cuda' requested but this machine has no CUDA device"))
    for module, argv, message in cases:
        code = (
            "import sys\n"
            f"from farm_warp import {module}\n"
            f"rc = {module}.main({argv!r})\n"
            "print(rc, 'newton' in sys.modules, 'mujoco_warp' in sys.modules)\n"
        )
        run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
        assert run.stdout.split() == ["2", "False", "False"], (module, argv, run.stdout, run.stderr[-500:])
        assert message in run.stderr and len(run.stderr.strip().splitlines()) == 1, (argv, run.stderr)


def test_commands_run_from_the_folder_that_holds_a_clone_named_farm_warp(tmp_path):
    """`git clone` names the checkout farm_warp; run from its parent, that folder must not shadow
    the installed package (an editable install in compat mode puts the checkout on the path)."""
    (tmp_path / "farm_warp").symlink_to(ROOT, target_is_directory=True)
    run = subprocess.run(
        [sys.executable, "-m", "farm_warp.train", "--help"], capture_output=True, text=True, cwd=tmp_path, timeout=120
    )
    assert run.returncode == 0, run.stderr[-800:]
    assert "--physics" in run.stdout


def test_wrong_names_get_the_closest_ones_and_cut_lists_say_so(embedded_library, tmp_path, capsys):
    from farm_warp.motion.selection import select_clips

    with pytest.raises(
        ValueError, match=r"--clips: clips not in the motions: 'walkk' \(did you mean 'walk'\?\); it has 15 clips"
    ):
        select_clips(embedded_library, ["walkk"])
    with pytest.raises(SystemExit):
        train_cli.build_parser().parse_args(["--preset", "smal"])
    assert "invalid choice: 'smal'" in (err := capsys.readouterr().err) and "(did you mean 'small'?)" in err
    split = ROOT / "benchmarks" / "splits" / "corpus_v9.json"
    assert train_cli.main(["--split", str(split)]) == 2
    assert "no such file (did you mean" in (err := capsys.readouterr().err) and "corpus_v1.json" in err
    assert data_cli.main(["play", "cartweel", "--quiet", "--out", str(tmp_path / "x.gif")]) == 2
    err = capsys.readouterr().err
    assert "'cartweel' (did you mean 'cartwheel'" in err and "it has 15 clips" in err and "(3 more, 15 in all)" in err


def test_next_steps_fit_the_result():
    """A base that tracks most of its clips is told to mine; one below MINE_FROM_SUCCESS to train
    longer (or mine with the shipped base), not to mine with itself."""
    from farm_warp.training.config import MINE_FROM_SUCCESS

    out = Path("runs/demo")
    good = train_cli.next_commands("base", out, ["embedded"], None, False, None, MINE_FROM_SUCCESS + 0.1, 50)
    assert "--stage mine --base-checkpoint runs/demo/checkpoints/best.pt" in good and "train longer" not in good
    poor = train_cli.next_commands("base", out, ["embedded"], None, False, None, 0.07, 50)
    assert poor.splitlines()[0] == "next (7% of its clips tracked; mining for FARM wants a base that tracks 50%):"
    assert "--stage mine --base-checkpoint runs/demo/checkpoints/best.pt" not in poor
    assert "--resume runs/demo --iterations 100   # train longer" in poor
    assert "checkpoints/base_fast.pt --motions embedded   # the shipped base" in poor
    unevaluated = train_cli.next_commands("base", out, None, None, True, None, None, 10)
    assert "no evaluation" in unevaluated and "--resume runs/demo          # continue training" in unevaluated


def test_one_refused_file_gets_one_line(tmp_path, capsys):
    text = tmp_path / "notes.bvh"
    text.write_text("a text file, not motion capture\n")
    assert data_cli.main(["import", str(text), "--out", str(tmp_path / "x.npz")]) == 2
    out, err = capsys.readouterr()
    assert (
        out == ""
        and err.strip()
        == f"error: {text}: not a BVH file: it does not start with HIERARCHY; {tmp_path / 'x.npz'} not written"
    )
    assert not (tmp_path / "x.npz").exists()


def test_a_reader_that_goes_away_ends_a_listing_quietly():
    """`data stats ... | head -1`: the listing stops without a BrokenPipeError traceback."""
    run = subprocess.run(
        f"{sys.executable} -m farm_warp.data stats embedded | head -1",
        shell=True,
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert len(run.stdout.splitlines()) == 1 and "Traceback" not in run.stderr, run.stderr[-800:]


def test_the_first_ctrl_c_is_a_request_and_the_second_stops_at_once(capsys):
    import os
    import signal
    import time

    from farm_warp.utils.interrupts import deferred_interrupt

    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        with deferred_interrupt("stopping at the next step") as asked:
            os.kill(os.getpid(), signal.SIGINT)
            assert asked.wait(5)
            assert "Ctrl-C: stopping at the next step (Ctrl-C again to stop at once)" in capsys.readouterr().err
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(5)  # the handler raises at once; the sleep is never finished
    assert signal.getsignal(signal.SIGINT) is before
