"""BVH import: the parser and its errors, retargeting checked against the source, folders and the cache."""

from __future__ import annotations

import dataclasses
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from farm_warp import data as data_cli
from farm_warp import skeleton as sk
from farm_warp.motion import bvh_retarget as br
from farm_warp.motion import bvh_rigs, sources
from farm_warp.motion import rotations as rot
from farm_warp.motion.bvh import forward_kinematics, parse_bvh, read_bvh
from farm_warp.motion.clip import MotionFileError
from farm_warp.motion.clip_cache import entry_path
from farm_warp.motion.fk import forward_kinematics as our_fk
from farm_warp.motion.fk import local_rotations, lowest_point
from farm_warp.motion.library import MotionLibrary

BODY = {n: i for i, n in enumerate(sk.BODY_NAMES)}
GROUPS = br.JOINT_GROUPS
Y_UP_TO_OURS = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # (x, y, z) -> (x, -z, y)

SMALL = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Arm
  {
    OFFSET 0 10 0
    CHANNELS 3 Xrotation Zrotation Yrotation
    End Site
    {
      OFFSET 5 0 0
    }
  }
  JOINT Slider
  {
    OFFSET 1 0 0
    CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  }
}
MOTION
Frames: 2
Frame Time: 0.5
1 2 3 90 0 0 0 0 0 1 0 0 0 0 0
0 0 0 0 0 0 90 90 0 4 5 6 0 0 0
"""


# ---------------------------------------------------------------------------- parser and FK
def test_parser_reads_the_hierarchy_and_forward_kinematics_follow_the_channel_order():
    m = parse_bvh(SMALL, "small.bvh")
    assert m.names == ["Hips", "Arm", "Slider"] and [j.parent for j in m.joints] == [-1, 0, 0]
    assert m.joints[1].channels == ("Xrotation", "Zrotation", "Yrotation")
    np.testing.assert_allclose(m.joints[1].end_site, [5, 0, 0])
    assert m.num_frames == 2 and m.fps == 2.0
    pos, mat = forward_kinematics(m)
    # Frame 0: the root at (1, 2, 3) turned 90 degrees about z: the arm's offset (0, 10, 0) points to -x.
    np.testing.assert_allclose(pos[0, 0], [1, 2, 3], atol=1e-9)
    np.testing.assert_allclose(pos[0, 1], [1 - 10, 2, 3], atol=1e-9)
    # The slider's position channels replace its OFFSET (Bandai's joints carry all six).
    np.testing.assert_allclose(pos[0, 2], [1, 2 + 1, 3], atol=1e-9)
    np.testing.assert_allclose(pos[1, 2], [4, 5, 6], atol=1e-9)
    # Frame 1: Arm's R = Rx(90) Rz(90) (the listed order): its x axis goes to z, y to x.
    np.testing.assert_allclose(mat[1, 1] @ [1, 0, 0], [0, 0, 1], atol=1e-9)
    np.testing.assert_allclose(mat[1, 1] @ [0, 1, 0], [-1, 0, 0], atol=1e-9)


def _mutate(old: str, new: str, count: int = 1) -> str:
    assert old in SMALL
    return SMALL.replace(old, new, count)


@pytest.mark.parametrize(
    "text, problem",
    [
        (SMALL[: SMALL.index("MOTION")], r"no MOTION section"),
        (
            _mutate("0 0 0 0 0 0 90 90 0 4 5 6 0 0 0", "0 0 0 0 0 0 90 90"),
            r"frame 1 \(line 25\) has 8 values, expected 15",
        ),
        (_mutate("1 2 3 90", "1 2 nan 90"), r"NaN or inf value in frame 0 \(line 24, channel Hips Zposition\)"),
        (_mutate("Frames: 2", "Frames: 0"), r"no frames \(Frames: 0\)"),
        (_mutate("Frame Time: 0.5", "Frame Time: 0"), r"Frame Time must be positive, got 0"),
        (_mutate("Frame Time: 0.5", "Frame Time: 1e6"), r"Frame Time 1e6 s is no motion-capture rate"),
        (_mutate("Frames: 2", "Frames: 3"), r"truncated: 'Frames: 3' but only 2 frame lines"),
        (_mutate("1 2 3 90", "1 2 x 90"), r"frame 0 \(line 24\): 'x' is not a number"),
        (
            _mutate("CHANNELS 3 Xrotation Zrotation Yrotation", "CHANNELS 3 Xrotation Wrotation Yrotation"),
            r"unknown channel name 'Wrotation' for joint Arm",
        ),
        (
            SMALL.replace("MOTION", "ROOT Other\n{\n  OFFSET 0 0 0\n  CHANNELS 0\n}\nMOTION"),
            r"holds several skeletons \(ROOT at lines 2 and 21\)",
        ),
        (
            _mutate("    End Site\n    {\n      OFFSET 5 0 0\n    }\n", "    End Site\n    {\n      OFFSET 5 0 0\n"),
            r"malformed hierarchy: unclosed",
        ),
        (_mutate("OFFSET 0 10 0", "OFFSET 0 ten 0"), r"malformed hierarchy: OFFSET needs 3 numbers"),
        (_mutate("CHANNELS 3 Xrotation", "CHANNELS 2 Xrotation"), r"malformed hierarchy"),
        ("MOTION\nFrames: 1\n", r"not a BVH file"),
    ],
)
def test_bad_files_give_one_line_naming_the_file_and_the_problem(tmp_path, text, problem):
    path = tmp_path / "bad.bvh"
    path.write_text(text)
    with pytest.raises(MotionFileError, match=problem) as e:
        read_bvh(path)
    message = str(e.value)
    assert message.startswith(f"{path}: ") and "\n" not in message


def test_an_unknown_rig_lists_its_joints_and_says_where_to_add_a_map(tmp_path):
    path = tmp_path / "robot.bvh"
    path.write_text(SMALL)
    with pytest.raises(MotionFileError, match="unknown rig") as e:
        br.retarget(path)
    message = str(e.value)
    assert message.startswith(str(path)) and "\n" not in message
    assert "Hips, Arm, Slider" in message and "SkeletonMap" in message and "farm_warp/motion/bvh_rigs.py" in message


# ---------------------------------------------------------------------------- a known answer
MIXAMO_NAMES = {
    "Pelvis": "Hips",
    "L_Hip": "LeftUpLeg",
    "L_Knee": "LeftLeg",
    "L_Ankle": "LeftFoot",
    "L_Toe": "LeftToeBase",
    "R_Hip": "RightUpLeg",
    "R_Knee": "RightLeg",
    "R_Ankle": "RightFoot",
    "R_Toe": "RightToeBase",
    "Torso": "Spine",
    "Spine": "Spine1",
    "Chest": "Spine2",
    "Neck": "Neck",
    "Head": "Head",
    "L_Thorax": "LeftShoulder",
    "L_Shoulder": "LeftArm",
    "L_Elbow": "LeftForeArm",
    "L_Wrist": "LeftHand",
    "L_Hand": "LeftHandMiddle1",
    "R_Thorax": "RightShoulder",
    "R_Shoulder": "RightArm",
    "R_Elbow": "RightForeArm",
    "R_Wrist": "RightHand",
    "R_Hand": "RightHandMiddle1",
}


def _file_cm(v) -> np.ndarray:
    """Our axes (z up) in metres -> a y-up file in centimetres: (x, y, z) -> (x, z, -y)."""
    return 100.0 * Y_UP_TO_OURS.T @ np.asarray(v, dtype=float)


def _mixamo_file(path: Path, frames: np.ndarray, frame_time: float) -> None:
    """A Mixamo-named rig ('mixamorig:' namespace) whose zero pose is our T-pose, bones ours."""
    children = {i: [j for j, p in enumerate(sk.PARENTS) if p == i] for i in range(sk.NUM_BODIES)}
    lines = ["HIERARCHY"]

    def joint(i: int, depth: int) -> None:
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if i == 0 else 'JOINT'} mixamorig:{MIXAMO_NAMES[sk.BODY_NAMES[i]]}")
        lines.append(pad + "{")
        lines.append(pad + "  OFFSET " + " ".join(f"{v:.6f}" for v in _file_cm(sk.OFFSET_ARRAY[i])))
        channels = "Zrotation Xrotation Yrotation"
        lines.append(
            pad + (f"  CHANNELS 6 Xposition Yposition Zposition {channels}" if i == 0 else f"  CHANNELS 3 {channels}")
        )
        for c in children[i]:
            joint(c, depth + 1)
        if not children[i]:
            lines.extend([pad + "  End Site", pad + "  {", pad + "    OFFSET 0 3 0", pad + "  }"])
        lines.append(pad + "}")

    joint(0, 0)
    lines += ["MOTION", f"Frames: {len(frames)}", f"Frame Time: {frame_time:.6f}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in frames]
    path.write_text("\n".join(lines) + "\n")


def test_a_known_pose_comes_out_as_known(tmp_path):
    """Our own skeleton as a Mixamo rig, 60 fps: the left knee bent 90 degrees, the right arm
    raised to the vertical, the root walking 0.6 m forward; the answer is our FK of the same."""
    t = 61
    x = np.linspace(0.0, 0.6, t)
    height = -sk.zero_pose_lowest_point()  # the T-pose's soles on the floor
    frames = np.zeros((t, 6 + 3 * sk.NUM_JOINTS))
    frames[:, :3] = [_file_cm([xi, 0.2, height]) for xi in x]

    def column(body: str, axis: str) -> int:  # channels Z, X, Y per joint, in body order
        return 6 + 3 * (BODY[body] - 1) + "ZXY".index(axis)

    frames[:, column("L_Knee", "Z")] = -90.0  # our +y (left) is the file's -z
    frames[:, column("R_Shoulder", "X")] = -90.0  # our x is the file's x
    path = tmp_path / "known.bvh"
    _mixamo_file(path, frames, 1.0 / 60.0)
    clip = br.retarget(path)
    assert (clip.meta["rig"], clip.meta["rest"], clip.meta["format"]) == ("Mixamo/LAFAN1", "zero pose", "bvh")
    assert clip.name == "known" and clip.fps == 30.0 and clip.num_frames == 31
    assert clip.meta["scale"] == pytest.approx(1.0) and clip.meta["source_fps"] == pytest.approx(60.0, rel=1e-3)
    assert all(v == pytest.approx(1.0, abs=0.01) for v in clip.meta["upper_body_scale"].values())

    names = sk.joint_names()
    expected = np.zeros(sk.NUM_DOFS)
    expected[names.index("L_Knee_y")] = np.pi / 2
    expected[names.index("R_Shoulder_x")] = -np.pi / 2
    np.testing.assert_allclose(clip.joint_q[:, names.index("R_Shoulder_x")], -np.pi / 2, atol=np.radians(3))
    # At 90 degrees the knee's x and z hinges align: only y and the sum x + z are defined.
    np.testing.assert_allclose(clip.joint_q[:, names.index("L_Knee_y")], np.pi / 2, atol=np.radians(2))
    knee_xz = clip.joint_q[:, names.index("L_Knee_x")] + clip.joint_q[:, names.index("L_Knee_z")]
    np.testing.assert_allclose(np.angle(np.exp(1j * knee_xz)), 0.0, atol=np.radians(2))
    local = local_rotations(torch.as_tensor(clip.body_quat, dtype=torch.float64))
    want = rot.from_euler_xyz(torch.as_tensor(expected).reshape(sk.NUM_JOINTS, 3)).expand_as(local)
    assert np.degrees(float(rot.angle_between(local, want).max())) < 2.0

    f64 = torch.float64
    root = torch.as_tensor(np.stack([x, np.full(t, 0.2), np.full(t, height)], 1)[::2], dtype=f64)
    ours, _ = our_fk(
        root,
        torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=f64).expand(len(root), 4),
        torch.as_tensor(expected).expand(len(root), -1),
    )
    offset = np.asarray(clip.meta["offset"])
    assert np.abs(offset).max() < 0.01  # the source's soles were on the floor already
    err = np.linalg.norm(clip.body_pos - (ours.numpy() + offset), axis=-1)
    assert err.max() < 0.005, f"body {sk.BODY_NAMES[err.max(0).argmax()]} off by {err.max():.4f} m"
    again = br.retarget(path)
    assert np.array_equal(again.joint_q, clip.joint_q) and np.array_equal(again.root_pos, clip.root_pos)


# ---------------------------------------------------------------------------- real clips vs their source
def _source_joints(path: Path, motion, clip) -> np.ndarray:
    """The source joints that drive our bodies, computed here from the file: FK, y up -> z up, every
    second frame of a 60 fps file (the clips are 30 fps), scaled as the clip's meta says (the legs
    by leg length, the trunk about the hips, each arm segment from its scaled parent) and shifted."""
    smap, index = bvh_rigs.detect_rig(motion)
    pos, _ = forward_kinematics(motion)
    pos = smap.unit_scale * pos @ Y_UP_TO_OURS.T * clip.meta["scale"]
    step = round(motion.fps / 30.0)
    src = np.full((clip.num_frames, sk.NUM_BODIES, 3), np.nan)
    for body, j in index.items():
        src[:, BODY[body]] = pos[::step][: clip.num_frames, j]
    scales = clip.meta["upper_body_scale"]
    hips = (src[:, BODY["L_Hip"]] + src[:, BODY["R_Hip"]]) / 2
    out = src.copy()
    arms = {
        f"{s}_{j}": f"{s}_{p}" for s in "LR" for p, j in (("Shoulder", "Elbow"), ("Elbow", "Wrist"), ("Wrist", "Hand"))
    }
    for body in sk.BODY_NAMES[1:]:
        if body in arms:
            parent = arms[body]
            out[:, BODY[body]] = out[:, BODY[parent]] + scales.get(body, 1.0) * (
                src[:, BODY[body]] - src[:, BODY[parent]]
            )
        elif not body.endswith(("Hip", "Knee", "Ankle", "Toe")):
            out[:, BODY[body]] = hips + scales["trunk"] * (src[:, BODY[body]] - hips)
    return out + np.asarray(clip.meta["offset"])


def _standing(src: np.ndarray, side: str, joints: tuple[str, ...] = ("Ankle", "Toe"), flat: bool = False) -> np.ndarray:
    """Frames where the source foot is low and slow: its ankle or toe joint (both where ``flat``)
    within 3 cm of the lowest that joint gets in the clip (both feet) and under 0.4 m/s horizontally."""
    hits = []
    for joint in joints:
        both = src[:, [BODY[f"L_{joint}"], BODY[f"R_{joint}"]], 2]
        p = src[:, BODY[f"{side}_{joint}"]]
        speed = np.linalg.norm(np.gradient(p[:, :2], axis=0), axis=-1) * 30.0
        hits.append((p[:, 2] < np.percentile(both, 2) + 0.03) & (speed < 0.4))
    return np.logical_and.reduce(hits) if flat else np.logical_or.reduce(hits)


def _errors(path: Path, motion) -> dict[str, np.ndarray]:
    clip = br.retarget_motion(motion, name=path.stem)
    src = _source_joints(path, motion, clip)
    out = {}
    for group, bodies in GROUPS.items():
        cols = [BODY[b] for b in bodies]
        out[group] = np.linalg.norm(clip.body_pos[:, cols] - src[:, cols], axis=-1).ravel()
    pos = torch.as_tensor(clip.body_pos, dtype=torch.float64)
    quat = torch.as_tensor(clip.body_quat, dtype=torch.float64)
    feet = []
    for side in "LR":
        low = lowest_point(pos, quat, [BODY[f"{side}_Ankle"], BODY[f"{side}_Toe"]]).numpy()
        feet.append(low[_standing(src, side)])
    out["standing_feet"] = np.concatenate(feet)
    for side in "LR":  # our sole's tilt where the source foot stands flat (heel and ball down)
        up = rot.rotate(
            quat[:, BODY[f"{side}_Ankle"]], torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64).expand(len(quat), 3)
        )
        tilt = np.degrees(np.arccos(np.clip(up[:, 2].numpy(), -1.0, 1.0)))
        out[f"flat_foot_tilt_{side}"] = tilt[_standing(src, side, flat=True)]
    hips = [BODY["L_Hip"], BODY["R_Hip"]]
    out["root_path"] = np.linalg.norm(clip.body_pos[:, hips, :2].mean(1) - src[:, hips, :2].mean(1), axis=-1)
    assert lowest_point(pos, quat).min() > 0.0
    return out


# Measured (mean over all frames of these files, cm): CMU hips 1.31, knees 0.88, ankles 0.74,
# shoulders 2.98, elbows 1.07, wrists 0.35; Bandai 1.10, 0.89, 0.99, 3.79, 2.09, 0.58; the
# LAFAN-named Bandai walk 1.12, 1.08, 1.13, 3.81, 1.68, 0.90. Bounds: those plus a margin. The
# shoulders keep the rigs' shoulder width, which the trunk's scale (set by its height) does not match.
MEAN_BOUND_CM = {"hips": 1.8, "knees": 1.5, "ankles": 1.5, "shoulders": 5.0, "elbows": 3.0, "wrists": 1.3}
# Our feet's tilt where the source's stand flat, median of both feet: 6.4 (CMU), 1.3 (Bandai) degrees.
FLAT_FOOT_TILT_BOUND = 10.0
# Standing feet (95th percentile of |lowest point|) measured 1.10 (CMU), 1.16 (Bandai), 1.23 cm (LAFAN-named);
# the root path (hip midpoint, horizontal) mean 0.47 / 0.51 / 0.24 cm, max 1.2 / 1.44 / 0.62 cm.
STANDING_FEET_BOUND = 0.02
ROOT_PATH_BOUND = (0.01, 0.025)  # mean, max (m)
CMU_FILES = ("002_01.bvh", "002_03.bvh", "006_02.bvh")  # walk, run, basketball dribble
BANDAI_FILES = ("dataset-1_walk_normal_001.bvh", "dataset-1_dash_normal_001.bvh", "dataset-1_bow_old_001.bvh")


def _check(errors: dict[str, np.ndarray], label: str) -> None:
    for group, bound in MEAN_BOUND_CM.items():
        mean = errors[group].mean() * 100
        assert mean < bound, f"{label}: {group} {mean:.2f} cm from the source (bound {bound} cm)"
    feet = np.abs(errors["standing_feet"])
    assert len(feet) > 20, f"{label}: hardly any standing frames?"
    assert np.percentile(feet, 95) < STANDING_FEET_BOUND, f"{label}: standing feet {np.percentile(feet, 95):.3f} m off"
    for side in "LR":
        tilt = np.median(errors[f"flat_foot_tilt_{side}"])
        assert tilt < FLAT_FOOT_TILT_BOUND, f"{label}: the flat-standing {side} foot tilts {tilt:.1f} degrees"
    root = errors["root_path"]
    assert root.mean() < ROOT_PATH_BOUND[0] and root.max() < ROOT_PATH_BOUND[1], (
        f"{label}: root path off by {root.mean():.3f} m (max {root.max():.3f})"
    )


@pytest.mark.parametrize("rig", ["cmu", "bandai"])
def test_real_clips_follow_their_source(rig, request):
    folder = request.getfixturevalue("cmu_bvh_dir" if rig == "cmu" else "bandai_bvh_dir")
    names = CMU_FILES if rig == "cmu" else BANDAI_FILES
    per_file = []
    for name in names:
        path = folder / name
        motion = read_bvh(path)
        if motion.num_frames > 400:  # a slice keeps the test short
            motion = dataclasses.replace(motion, values=motion.values[:400])
        per_file.append(_errors(path, motion))
    _check({k: np.concatenate([e[k] for e in per_file]) for k in per_file[0]}, f"{rig}: {', '.join(names)}")


BONES = {
    "thighs": [("L_Hip", "L_Knee"), ("R_Hip", "R_Knee")],
    "shins": [("L_Knee", "L_Ankle"), ("R_Knee", "R_Ankle")],
    "upper arms": [("L_Shoulder", "L_Elbow"), ("R_Shoulder", "R_Elbow")],
    "forearms": [("L_Elbow", "L_Wrist"), ("R_Elbow", "R_Wrist")],
}
# Mean angle between our bones and the source's (its own FK, unscaled), degrees, measured on the
# files below: CMU CC_Base thighs 1.5, shins 0.7, upper arms 6.0, forearms 1.0; Bandai 1.6, 0.9,
# 5.0, 3.5; cgspeed 4.2, 0.8, 14.0, 3.0. The upper arms follow the shoulders, which the trunk's
# scale places: cgspeed's short trunk (scaled 1.38x by its height) puts them wider than ours.
BONE_BOUND_DEG = {
    "CC_Base": {"thighs": 3.0, "shins": 2.0, "upper arms": 8.0, "forearms": 3.0},
    "BandaiNamco": {"thighs": 3.0, "shins": 2.0, "upper arms": 7.0, "forearms": 5.0},
    "CMU cgspeed": {"thighs": 6.0, "shins": 3.0, "upper arms": 16.0, "forearms": 5.0},
}


def _bone_angles(motion, clip) -> dict[str, np.ndarray]:
    smap, index = bvh_rigs.detect_rig(motion)
    pos, _ = forward_kinematics(motion)
    pos = pos[clip.meta["dropped_leading_frames"] :]  # the clip starts after them
    src = (pos @ Y_UP_TO_OURS.T)[:: round(motion.fps / 30.0)][: clip.num_frames]
    n = min(len(src), clip.num_frames)
    out = {}
    for group, bones in BONES.items():
        angles = []
        for a, b in bones:
            u = src[:n, index[b]] - src[:n, index[a]]
            v = clip.body_pos[:n, BODY[b]] - clip.body_pos[:n, BODY[a]]
            cos = (u * v).sum(-1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
            angles.append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
        out[group] = np.concatenate(angles)
    return out


@pytest.mark.parametrize(
    "fixture, name",
    [
        ("cmu_bvh_dir", "007_01.bvh"),
        ("bandai_bvh_dir", "dataset-1_walk_normal_001.bvh"),
        ("cgspeed_bvh_dir", "07_01_first37.bvh"),
    ],
)
def test_bones_point_where_the_source_s_own_kinematics_put_them(fixture, name, request):
    """Every rig's limbs, against the file's own forward kinematics: the CMU cgspeed rig (unit
    1/0.45 inch, spine LowerBack / Spine / Spine1) as the others."""
    path = request.getfixturevalue(fixture) / name
    motion = read_bvh(path)
    if motion.num_frames > 400:  # a slice keeps the test short
        motion = dataclasses.replace(motion, values=motion.values[:400])
    clip = br.retarget_motion(motion)
    bounds = BONE_BOUND_DEG[clip.meta["rig"]]
    for group, angles in _bone_angles(motion, clip).items():
        assert angles.mean() < bounds[group], f"{name}: {group} {angles.mean():.1f} degrees off (bound {bounds[group]})"
    if clip.meta["rig"] != "CMU cgspeed":
        return
    assert 0.9 < clip.meta["scale"] < 1.1, "in units of 1/0.45 inch its legs are about ours in length"
    # a cgspeed-like rig that names its spine otherwise is told what differs
    renamed = parse_bvh(re.sub(r"JOINT Spine1\b", "JOINT Chest", path.read_text()), "renamed.bvh")
    with pytest.raises(MotionFileError) as e:
        bvh_rigs.detect_rig(renamed)
    message = str(e.value)
    assert "the closest, CMU cgspeed, lacks Spine1" in message and "has no use for LHipJoint" in message
    assert "Hips > LowerBack > Spine > Chest > Neck > Neck1 > Head (7 joints)" in message


def test_a_lafan_style_rig_without_a_t_pose_is_calibrated_on_the_clip(bandai_bvh_dir):
    """Bandai's rig (bones along local x, like LAFAN1's) renamed to LAFAN1 names: the Mixamo/LAFAN1
    map finds no T-pose in its zero pose and measures the rest corrections on the clip itself."""
    path = bandai_bvh_dir / BANDAI_FILES[0]
    text = path.read_text()
    rename = {"Chest": "Spine2"}
    for s, side in (("_L", "Left"), ("_R", "Right")):
        for ours, theirs in (
            ("UpperLeg", "UpLeg"),
            ("LowerLeg", "Leg"),
            ("Foot", "Foot"),
            ("Toes", "Toe"),
            ("Shoulder", "Shoulder"),
            ("UpperArm", "Arm"),
            ("LowerArm", "ForeArm"),
            ("Hand", "Hand"),
        ):
            rename[ours + s] = side + theirs
    lafan = re.sub(r"(JOINT|ROOT) (\S+)", lambda m: f"{m.group(1)} {rename.get(m.group(2), m.group(2))}", text)
    motion = parse_bvh(lafan, "lafan.bvh")
    clip = br.retarget_motion(motion)
    assert (clip.meta["rig"], clip.meta["rest"]) == ("Mixamo/LAFAN1", "calibrated on the clip")
    _check(_errors(Path("lafan.bvh"), motion), "LAFAN-named Bandai")
    # The legs agree with the Bandai map's result (its corrections measured on all 167 clips).
    bandai = br.retarget(path)
    legs = [BODY[f"{s}_{j}"] for s in "LR" for j in ("Hip", "Knee", "Ankle", "Toe")]
    assert np.linalg.norm(bandai.body_pos[:, legs] - clip.body_pos[:, legs], axis=-1).mean() < 0.01


def test_the_shipped_rest_corrections_are_what_calibration_measures(cmu_bvh_dir):
    """calibrate_rest on a handful of trials reproduces CC_BASE.rest (measured on all 42)."""
    clips = []
    for name in ("002_01.bvh", "002_03.bvh", "005_01.bvh", "006_02.bvh", "007_01.bvh"):
        motion = read_bvh(cmu_bvh_dir / name)
        smap, index = bvh_rigs.detect_rig(motion)
        src = br.source_motion(motion, smap, index)
        clips.append((src, br.source_contacts(src.pos * sk.leg_length() / br.leg_length(src))))
    measured = torch.as_tensor(br.calibrate_rest(clips))
    for body, angles in bvh_rigs.CC_BASE.rest.items():
        shipped = rot.from_euler_xyz(torch.tensor(np.radians(angles)))
        off = np.degrees(float(rot.angle_between(shipped, measured[BODY[body]])))
        # Limbs are pinned by their hinge planes, feet by standing frames; trunk and head by upright frames.
        assert off < (4.0 if body[2:] in ("Hip", "Knee", "Shoulder", "Elbow") else 12.0), f"{body}: {off:.1f} degrees"


# ---------------------------------------------------------------------------- folders, the CLI and the cache
@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    path = tmp_path / "cache"
    monkeypatch.setenv("FARM_WARP_CACHE", str(path))
    return path


def test_a_mixed_folder_loads_the_good_files_and_names_the_bad_one(tmp_path, cache, cmu_bvh_dir, asap_dir, capsys):
    folder = tmp_path / "mixed"
    folder.mkdir()
    shutil.copy(cmu_bvh_dir / "002_03.bvh", folder)
    text = (cmu_bvh_dir / "002_01.bvh").read_text()
    (folder / "cut.bvh").write_text(text[: text.index("MOTION")])
    amass = min(asap_dir.glob("*.npz"))
    shutil.copy(amass, folder)
    shutil.copy(Path(__file__).resolve().parents[1] / "assets" / "deepmimic" / "humanoid3d_run.txt", folder)
    (folder / "LICENSE.txt").write_text("not a motion")
    library = sources.load_spec(str(folder), progress=False)
    assert sorted(library.names) == sorted(["002_03", amass.stem, "run"]) and library.datasets == ["mixed"]
    warned = capsys.readouterr().err
    assert "cut.bvh" in warned and "no MOTION section" in warned and "LICENSE" not in warned
    formats = {c.name: c for c in library.clips}
    assert formats["run"].source.endswith("humanoid3d_run.txt") and formats["002_03"].fps == 30.0
    # The CLI writes the same three into one library and reports the bad file.
    out = tmp_path / "lib.npz"
    assert data_cli.main(["import", str(folder), "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert re.search(r"SKIP .*cut\.bvh: no MOTION section", printed)
    assert sorted(MotionLibrary.load(out).names) == sorted(library.names)
    # A single .bvh is a spec of its own, named after the file.
    single = sources.load_spec(str(folder / "002_03.bvh"), progress=False)
    assert single.names == ["002_03"] and single.datasets == ["002_03"]


def test_retargeted_clips_are_cached_per_file(tmp_path, cache, cmu_bvh_dir, monkeypatch):
    calls = []
    real = br.retarget

    def counting(path, *args, **kwargs):
        calls.append(Path(path).name)
        return real(path, *args, **kwargs)

    monkeypatch.setattr(br, "retarget", counting)
    path = tmp_path / "clip.bvh"
    shutil.copy(cmu_bvh_dir / "002_03.bvh", path)
    first = sources.load_motion_file(path)
    again = sources.load_motion_file(path)
    assert calls == ["clip.bvh"], "the second load did not come from the cache"
    assert np.array_equal(first.body_pos, again.body_pos) and again.meta["rig"] == "CC_Base"
    # The same bytes under another name: a hit, named after the new file.
    other = tmp_path / "renamed.bvh"
    shutil.copy(path, other)
    assert sources.load_motion_file(other).name == "renamed" and calls == ["clip.bvh"]
    # A changed file is imported again: the root moved 10 cm along the file's x.
    motion = read_bvh(path)
    lines = path.read_text().splitlines()
    first_frame = len(lines) - motion.num_frames
    for k in range(first_frame, len(lines)):
        values = lines[k].split()
        values[0] = f"{float(values[0]) + 10.0:.6f}"
        lines[k] = " ".join(values)
    path.write_text("\n".join(lines) + "\n")
    moved = sources.load_motion_file(path)
    assert calls == ["clip.bvh", "clip.bvh"]
    shift = moved.root_pos[:, 0] - first.root_pos[:, 0]
    np.testing.assert_allclose(shift, 0.1 * moved.meta["scale"], atol=0.005)
    # A damaged entry is rebuilt.
    entry = entry_path(path, "bvh", br.fingerprint())
    assert entry.is_file()
    entry.write_bytes(b"PK\x03\x04 not a zip")
    rebuilt = sources.load_motion_file(path)
    assert calls == ["clip.bvh"] * 3 and np.array_equal(rebuilt.body_pos, moved.body_pos)
    sources.load_motion_file(path)  # and the rebuilt entry serves the next load
    assert len(calls) == 3
    # So is a readable entry whose metadata is not what the cache writes.
    with np.load(entry, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    np.savez(entry, **{**arrays, "info": np.array("[1, 2]")})
    sources.load_motion_file(path)
    assert len(calls) == 4


def test_a_leading_glitch_frame_is_cut_away(cmu_bvh_dir, cgspeed_bvh_dir):
    """CMU subject 7's trials begin with one frame 1.8 m from the rest (the plausibility check's
    PD replay lost them at once), and the "cgspeed" conversions with a rest pose, arms out, from
    which the joints snap to the capture: the importer drops such frames, and the motion starts
    where it should."""
    root = np.zeros((10, 1, 3))
    root[1:, 0, 0] = 1.8 + 0.02 * np.arange(9)  # frame 0 elsewhere, then a walk at 1.2 m/s (60 fps)
    assert br.leading_jumps(root, 0, 60.0) == 1
    assert br.leading_jumps(root[1:], 0, 60.0) == 0
    third = root[1:].copy()
    third[3, 0, 0] += 1.8  # one bad frame at index 3: the first four frames go
    assert br.leading_jumps(third, 0, 60.0) == 4
    late = root[1:].copy()
    late[br.LEADING_GLITCH_FRAMES, 0, 0] += 1.8  # past the first frames: not cut (the importer refuses it)
    assert br.leading_jumps(late, 0, 60.0) is None
    # the root still, the other joints 0.3 m away on average in the first frame: a snap
    body = np.repeat(root[1:], 4, axis=1)
    body[:, 1:, 2] += 1.0
    assert br.leading_jumps(body, 0, 60.0) == 0
    snap = body.copy()
    snap[0, 1:, 1] += 0.4
    assert br.leading_jumps(snap, 0, 60.0) == 1
    for directory, name in ((cmu_bvh_dir, "007_04.bvh"), (cgspeed_bvh_dir, "07_01_first37.bvh")):
        motion = read_bvh(directory / name)
        motion = dataclasses.replace(motion, values=motion.values[:120])
        clip = br.retarget_motion(motion)
        assert clip.meta["dropped_leading_frames"] == 1, name
        steps = np.linalg.norm(np.diff(clip.body_pos, axis=0), axis=-1).mean(-1)
        assert steps.max() < 0.1, f"{name}: the clip still jumps {steps.max():.2f} m between frames"


def test_files_read_by_several_processes_are_the_clips_one_reads(tmp_path, monkeypatch, bandai_bvh_dir):
    """import_motions reads files of named-reader formats in worker processes where there are
    enough of them: the same clips, in the same order, with the same skips."""
    names = ["dataset-1_bow_sad_001.bvh", "dataset-1_bye_sad_001.bvh", "dataset-1_byebye_sad_001.bvh"]
    files = [bandai_bvh_dir / n for n in names]
    bad = tmp_path / "notes.bvh"
    bad.write_text("not motion capture\n")
    files.insert(1, bad)
    monkeypatch.setattr(sources, "PARALLEL_MIN_FILES", 2)
    reports = []
    for workers in (1, 2):
        monkeypatch.setenv("FARM_WARP_CACHE", str(tmp_path / f"cache{workers}"))  # each reads every file itself
        reports.append(sources.import_motions(files, dataset="d", progress=False, workers=workers))
    one, two = reports
    assert [p for p, _ in one.skipped] == [p for p, _ in two.skipped] == [bad]
    assert [p for p, _ in one.imported] == [p for p, _ in two.imported] == [files[0], *files[2:]]
    for (_, a), (_, b) in zip(one.imported, two.imported, strict=True):
        assert a.name == b.name and a.meta["dataset"] == b.meta["dataset"] == "d"
        assert np.array_equal(a.joint_q, b.joint_q) and np.array_equal(a.root_pos, b.root_pos)
    assert (tmp_path / "cache2").exists(), "the worker processes write the per-file cache too"
