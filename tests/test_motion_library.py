"""MotionLibrary files, the batch importer's reports, and the data CLI."""

import numpy as np
import pytest

from farm_warp import data as data_cli
from farm_warp.motion.amass import load_amass
from farm_warp.motion.clip import MotionFileError
from farm_warp.motion.library import FRAME_ARRAYS, MotionLibrary
from farm_warp.motion.sources import load_motions


@pytest.fixture(scope="module")
def asap_clips(asap_dir):
    return [load_amass(p) for p in sorted(asap_dir.glob("*.npz"))[:3]]


def test_library_packs_saves_and_loads(tmp_path, asap_clips):
    lib = MotionLibrary.from_clips(asap_clips, dataset="asap")
    assert lib.num_clips == 3 and lib.num_frames == sum(c.num_frames for c in asap_clips)
    path = lib.save(tmp_path / "lib.npz")
    back = MotionLibrary.load(path)
    assert back.names == lib.names and back.datasets == ["asap"]
    for k in FRAME_ARRAYS:
        assert np.array_equal(back._np[k], lib._np[k])
    c1 = back.clip_arrays(1)
    assert np.array_equal(c1["body_pos"], asap_clips[1].body_pos)
    assert np.allclose(back.durations, [c.duration for c in asap_clips])
    # the torch views share the Warp arrays' memory
    assert back.frames["body_pos"].data_ptr() == back.wp["body_pos"].ptr
    assert back.manifest()[0]["name"] == asap_clips[0].name
    sub = back.select([asap_clips[2].name])
    assert sub.num_clips == 1 and np.array_equal(sub.clip_arrays(0)["joint_q"], asap_clips[2].joint_q)


def test_a_failed_save_leaves_no_file(tmp_path, asap_clips, monkeypatch):
    lib = MotionLibrary.from_clips(asap_clips)

    def broken_savez(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", broken_savez)
    with pytest.raises(OSError, match="disk full"):
        lib.save(tmp_path / "lib.npz")
    assert list(tmp_path.iterdir()) == []


def test_loading_something_else_names_the_file(tmp_path):
    np.savez(tmp_path / "amass_like.npz", poses=np.zeros((3, 72)))
    with pytest.raises(MotionFileError, match="not a farm_warp motion library") as e:
        MotionLibrary.load(tmp_path / "amass_like.npz")
    assert "amass_like.npz" in str(e.value)
    with pytest.raises(MotionFileError, match="no such file"):
        load_motions([str(tmp_path / "missing")])
    (tmp_path / "empty").mkdir()
    with pytest.raises(MotionFileError, match="contains no motion files"):
        load_motions([str(tmp_path / "empty")])


def test_import_cli_skips_bad_files_reports_them_and_writes_the_rest(tmp_path, asap_dir, capsys):
    src = tmp_path / "mixed"
    src.mkdir()
    good = sorted(asap_dir.glob("*.npz"))[:2]
    for p in good:
        (src / p.name).write_bytes(p.read_bytes())
    np.savez(src / "broken.npz", poses=np.full((4, 72), np.nan), trans=np.zeros((4, 3)), mocap_framerate=30.0)
    out = tmp_path / "lib.npz"
    assert data_cli.main(["import", str(src), "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "SKIP" in printed and "broken.npz" in printed and "NaN" in printed
    lib = MotionLibrary.load(out)
    assert sorted(lib.names) == sorted(p.stem for p in good) and lib.datasets == ["mixed"]
    # nothing usable: exit 1 and no file
    bad_only = tmp_path / "bad"
    bad_only.mkdir()
    (bad_only / "x.npz").write_text("junk")
    assert (
        data_cli.main(["import", str(bad_only), "--out", str(tmp_path / "none.npz"), "--quiet"]) == 2
    )  # bad input: exit code 2, as in every CLI
    assert not (tmp_path / "none.npz").exists()


def test_import_merges_the_libraries_it_wrote(tmp_path, asap_dir, capsys):
    """Libraries imported apart merge into one, their clips and datasets as they are; one inside a
    folder is skipped, saying what it is."""
    asap, embedded = tmp_path / "asap.npz", tmp_path / "embedded.npz"
    assert data_cli.main(["import", str(asap_dir), "--out", str(asap), "--quiet", "--compact"]) == 0
    assert data_cli.main(["import", "embedded", "--out", str(embedded), "--quiet"]) == 0
    folder = tmp_path / "more"
    folder.mkdir()
    (folder / "inside.npz").write_bytes(embedded.read_bytes())
    capsys.readouterr()
    both = tmp_path / "both.npz"
    assert data_cli.main(["import", str(asap), str(embedded), str(folder), "--out", str(both), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "inside.npz: a farm_warp motion library, not an AMASS file: name it on its own" in out
    merged, parts = MotionLibrary.load(both), [MotionLibrary.load(asap), MotionLibrary.load(embedded)]
    assert merged.names == parts[0].names + parts[1].names
    assert [c.dataset for c in merged.clips] == [c.dataset for p in parts for c in p.clips]
    np.testing.assert_array_equal(
        merged.frames["joint_q"].numpy(), np.concatenate([p.frames["joint_q"].numpy() for p in parts])
    )
    # the same clips twice would sit on both sides of a split: refused, naming the dataset
    assert data_cli.main(["import", str(embedded), "embedded", "--out", str(tmp_path / "twice.npz"), "--quiet"]) == 2
    assert "clip 'walk' comes twice from dataset 'deepmimic'" in capsys.readouterr().err


def test_plausibility_check_and_drop_from_the_cli(tmp_path, asap_dir, capsys):
    """jump_forward level 1 and 4: the PD replay keeps level 1 in every window it plays to the
    end, and loses level 4 once, 0.37 s into its third second (measured on the 2-core CPU): a
    --min-hold of 0.5 s drops level 4 with the reason and keeps level 1."""
    src = tmp_path / "two"
    src.mkdir()
    for level in (1, 4):
        name = f"video_jump_forward_level{level}_filter_amass.npz"
        (src / name).write_bytes((asap_dir / name).read_bytes())
    assert data_cli.main(["inspect", str(src), "--check", "--quiet"]) == 0
    printed = capsys.readouterr().out
    flagged = printed[printed.index("plausibility:") :]
    assert "of 2 clips flagged" in flagged and "level1" not in flagged, flagged
    out = tmp_path / "kept.npz"
    argv = ["import", str(src), "--out", str(out), "--drop-implausible", "--min-hold", "0.5", "--compact", "--quiet"]
    assert data_cli.main(argv) == 0
    printed = capsys.readouterr().out
    assert "DROP  video_jump_forward_level4_filter_amass" in printed and "in under 0.5 s" in printed, printed
    assert MotionLibrary.load(out).names == ["video_jump_forward_level1_filter_amass"]


def test_inspect_and_stats_cli(tmp_path, asap_dir, capsys):
    png = tmp_path / "speed.png"
    assert data_cli.main(["stats", str(asap_dir), "--png", str(png), "--quiet"]) == 0
    assert png.stat().st_size > 1000 and png.read_bytes()[:4] == b"\x89PNG"
    out = capsys.readouterr().out
    assert "video_walk_level1_filter_amass" in out and "peak" in out
    assert data_cli.main(["inspect", str(asap_dir), "--quiet"]) == 0
    assert "31 clips" in capsys.readouterr().out


def test_a_compact_library_file_is_small_and_loads_the_same_motion(embedded_library, tmp_path):
    """Only the root trajectory and hinge angles are stored; loading re-derives the rest by FK."""
    library = embedded_library.select(["walk", "backflip", "roll"])
    full, compact = library.save(tmp_path / "full.npz"), library.save(tmp_path / "small.npz", compact=True)
    assert compact.stat().st_size < full.stat().st_size / 5
    again = MotionLibrary.load(compact)
    assert again.names == library.names and again.manifest() == library.manifest()
    for key in ("body_pos", "body_quat", "body_lin_vel", "body_ang_vel", "joint_q", "joint_qd"):
        a, b = library.frames[key].numpy(), again.frames[key].numpy()
        np.testing.assert_allclose(b, a, atol=2e-4 if key.endswith("vel") else 1e-5, err_msg=key)


def test_hinge_angles_stay_in_the_joint_ranges_with_the_same_poses():
    """A wrist turning three times about a hinge near gimbal lock: followed freely its angles would
    wind past the joint's +-180 degrees (some corpus clips reached 27 rad, and a reset there blew the
    physics up). The angles stay in range (within HINGE_MARGIN of the limits), every frame keeps its
    rotation, and the clip's hinge velocities are the motion's, not a turn per frame where a track is
    moved into range."""
    import torch

    from farm_warp import skeleton as sk
    from farm_warp.motion import rotations as rot
    from farm_warp.motion.clip import continuous_hinge_angles, finite_difference, hinge_ranges, make_clip

    t = 90
    spin = torch.linspace(0.0, 6 * np.pi, t, dtype=torch.float64)
    angles = torch.zeros(t, sk.NUM_BODIES - 1, 3, dtype=torch.float64)
    wrist = sk.BODY_NAMES.index("R_Wrist") - 1
    angles[:, wrist, 0] = spin
    angles[:, wrist, 1] = np.radians(89.0)
    angles[:, wrist, 2] = -0.5 * spin
    local = rot.from_euler_xyz(angles)
    q = continuous_hinge_angles(local)
    lower, upper = hinge_ranges()
    assert (q >= lower - 1e-9).all() and (q <= upper + 1e-9).all(), q.max()
    back = rot.from_euler_xyz(torch.as_tensor(q).reshape(t, sk.NUM_BODIES - 1, 3))
    assert rot.angle_between(back, local).max() < 1e-6
    # an unbounded track of the same poses (as files imported before the ranges hold them)
    free = angles.reshape(t, sk.NUM_DOFS).numpy()
    root_pos, root_quat = np.zeros((t, 3)), np.tile([0.0, 0.0, 0.0, 1.0], (t, 1))
    clip = make_clip("spin", "test", root_pos, root_quat, free, ground=False)
    assert (clip.joint_q >= lower - 1e-6).all() and (clip.joint_q <= upper + 1e-6).all()
    np.testing.assert_allclose(clip.joint_qd, finite_difference(free, 1 / 30), atol=1e-4)
    from farm_warp.motion.fk import forward_kinematics

    body_pos, body_quat = forward_kinematics(
        torch.as_tensor(root_pos), torch.as_tensor(root_quat), torch.as_tensor(free)
    )  # the free track's poses
    np.testing.assert_allclose(clip.body_pos, body_pos.numpy(), atol=1e-5)
    assert rot.angle_between(torch.as_tensor(clip.body_quat, dtype=torch.float64), body_quat).max() < 1e-5
    # a track that only grazes its limit is left alone: the limit holds the joint there
    graze = np.zeros((t, sk.NUM_DOFS))
    graze[:, 0] = np.linspace(3.0, np.pi + 0.1, t)
    assert np.array_equal(
        make_clip("graze", "test", root_pos, root_quat, graze, ground=False).joint_q, graze.astype(np.float32)
    )


def test_a_library_file_with_wound_up_hinge_tracks_loads_them_in_range(embedded_library, tmp_path):
    """A full (not compact) library written before the ranges were kept loads its hinge angles moved
    into the ranges by whole turns, its velocities and body frames as stored."""
    from farm_warp.motion.clip import hinge_ranges

    frames = {k: v.copy() for k, v in embedded_library._np.items()}
    frames["joint_q"][:, 0] += 4 * np.pi  # two whole turns: the same poses
    path = MotionLibrary(frames, embedded_library.clips).save(tmp_path / "old.npz")
    again = MotionLibrary.load(path)
    lower, upper = hinge_ranges()
    assert (again._np["joint_q"] >= lower - 1e-5).all() and (again._np["joint_q"] <= upper + 1e-5).all()
    turns = (again._np["joint_q"] - embedded_library._np["joint_q"]) / (2 * np.pi)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-5)  # whole turns apart: the same poses
    assert np.array_equal(again._np["joint_qd"], embedded_library._np["joint_qd"])


def test_quaternion_tracks_are_made_continuous_as_frame_by_frame_flips_would():
    """clip._continuous (all frames at once) against the frame-by-frame rule it replaces: frame i
    flips when its dot with frame i - 1, as flipped, is negative; exact zeros included."""
    import torch

    from farm_warp.motion.clip import _continuous

    def frame_by_frame(q):
        q = q.clone()
        for i in range(1, len(q)):
            q[i] = torch.where((q[i] * q[i - 1]).sum(-1, keepdim=True) < 0, -q[i], q[i])
        return q

    g = torch.Generator().manual_seed(0)
    tracks = [torch.randn(*shape, generator=g, dtype=torch.float64) for shape in ((1, 4), (2, 4), (60, 4), (90, 24, 4))]
    turn = torch.tensor([[1.0, 0, 0, 0], [0, 1, 0, 0], [-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 1, 0], [-1, 0.1, 0, 0]])
    tracks.append(turn)  # consecutive frames at right angles: dots of exactly zero
    for q in tracks:
        got, want = _continuous(q), frame_by_frame(q)
        assert torch.equal(got, want) and torch.equal(torch.signbit(got), torch.signbit(want)), q.shape
