"""AMASS / SMPL ``.npz`` import onto our humanoid (no SMPL model files needed).

AMASS stores, per frame, axis-angle rotations of the SMPL joints relative to their
parents (``poses``, SMPL joint order, in SMPL's body frame: y up, z forward, x left)
and the root translation (``trans``, metres, in AMASS's z-up world). Our body frames
are x forward, y left, z up, so a rotation R in SMPL's frame is M^T R M in ours, with
M the change of basis below; the root's world rotation is R_root M.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from farm_warp import skeleton as sk
from farm_warp.motion import rotations as rot
from farm_warp.motion.clip import (
    FPS,
    Clip,
    MotionFileError,
    check_finite,
    check_translation,
    continuous_hinge_angles,
    make_clip,
    resample,
)

# v_smpl = M v_ours: our x (forward) is SMPL's z, our y (left) SMPL's x, our z (up) SMPL's y.
SMPL_FROM_OURS = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
POSE_WIDTHS = {72: "SMPL", 156: "SMPL-H", 165: "SMPL-X"}
BODY_JOINTS_SMPLH = 22  # SMPL-H / SMPL-X: root + 21 body joints; their hands replace SMPL's L_Hand/R_Hand
FRAMERATE_KEYS = ("mocap_framerate", "mocap_frame_rate")
MIN_FPS, MAX_FPS = 1.0, 1000.0


def _basis_quat(dtype=torch.float64) -> torch.Tensor:
    return rot.from_matrix(torch.as_tensor(SMPL_FROM_OURS, dtype=dtype))


def smpl_to_ours_local(q_smpl: torch.Tensor) -> torch.Tensor:
    """Rotation quaternions in SMPL's body frame -> the same rotations in our body frame."""
    qm = _basis_quat(q_smpl.dtype)
    return rot.multiply(rot.multiply(rot.conjugate(qm), q_smpl), qm)


def ours_to_smpl_local(q_ours: torch.Tensor) -> torch.Tensor:
    qm = _basis_quat(q_ours.dtype)
    return rot.multiply(rot.multiply(qm, q_ours), rot.conjugate(qm))


def read_amass(path: str | Path) -> tuple[np.ndarray, np.ndarray, float]:
    """Read and validate ``poses`` (T, 24, 3 axis-angle, SMPL order), ``trans`` (T, 3) and the fps."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            magic = f.read(4)
    except FileNotFoundError:
        raise MotionFileError(path, "file not found") from None
    except OSError as e:
        raise MotionFileError(path, f"unreadable ({e})") from None
    if magic != b"PK\x03\x04":
        raise MotionFileError(path, "not an .npz archive (AMASS files are numpy .npz zip archives)")
    try:
        data = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise MotionFileError(path, "file not found") from None
    except Exception as e:  # zip errors, pickled objects, truncated files
        raise MotionFileError(path, f"cannot be read as an AMASS .npz ({type(e).__name__}: {e})") from None
    if not hasattr(data, "files"):
        raise MotionFileError(path, "is a single .npy array, not an AMASS .npz archive")
    with data:
        keys = set(data.files)
        for key in ("poses", "trans"):
            if key not in keys and "meta" in keys and _is_library(path):
                raise MotionFileError(
                    path,
                    "a farm_warp motion library, not an AMASS file: name it on its own "
                    "(--motions FILE loads it, data import FILE merges it)",
                )
            if key not in keys:
                raise MotionFileError(path, f"missing key '{key}' (keys present: {sorted(keys)})")
        fps_key = next((k for k in FRAMERATE_KEYS if k in keys), None)
        if fps_key is None:
            raise MotionFileError(path, f"unknown frame rate: neither {' nor '.join(FRAMERATE_KEYS)} is present")
        try:
            poses = np.asarray(data["poses"], dtype=np.float64)
            trans = np.asarray(data["trans"], dtype=np.float64)
            fps = float(np.asarray(data[fps_key]).reshape(-1)[0])
        except (ValueError, TypeError, IndexError) as e:
            raise MotionFileError(path, f"unreadable values ({e})") from None
    if not np.isfinite(fps) or not MIN_FPS <= fps <= MAX_FPS:
        raise MotionFileError(path, f"unknown frame rate: {fps_key} = {fps} (expected {MIN_FPS:g}-{MAX_FPS:g} fps)")
    known = ", ".join(f"{w} ({name})" for w, name in POSE_WIDTHS.items())
    if poses.ndim != 2:
        raise MotionFileError(
            path, f"wrong shape: 'poses' is {poses.shape}, expected (frames, width) with width {known}"
        )
    if poses.shape[1] not in POSE_WIDTHS:
        raise MotionFileError(
            path, f"unknown pose width {poses.shape[1]} in 'poses' {poses.shape}: the known widths are {known}"
        )
    t = poses.shape[0]
    if t == 0:
        raise MotionFileError(path, "empty clip: 'poses' has no frames")
    if t < 2:
        raise MotionFileError(path, "a clip needs at least 2 frames, got 1")
    if trans.shape != (t, 3):
        raise MotionFileError(path, f"wrong shape: 'trans' is {trans.shape}, expected ({t}, 3) to match 'poses'")
    check_finite(path, "poses", poses)
    check_finite(path, "trans", trans)
    check_translation(path, trans, fps)
    if poses.shape[1] == 72:
        aa = poses.reshape(t, 24, 3)
    else:  # SMPL-H / SMPL-X: keep the 22 body joints, hands at rest
        aa = np.zeros((t, 24, 3))
        aa[:, :BODY_JOINTS_SMPLH] = poses[:, : 3 * BODY_JOINTS_SMPLH].reshape(t, BODY_JOINTS_SMPLH, 3)
    return aa, trans, fps


def _quats_to_hinges(q_smpl: torch.Tensor, trans: torch.Tensor):
    """SMPL rotations (T, 24, 4) + trans -> our root position, root quaternion and 69 hinge angles."""
    qm = _basis_quat()
    root = rot.multiply(q_smpl[:, 0], qm)  # world rotation of our pelvis frame
    local = smpl_to_ours_local(q_smpl[:, list(sk.OURS_TO_SMPL[1:])])  # (T, 23, 4), our order
    return trans.numpy(), root.numpy(), continuous_hinge_angles(local)


def load_amass(path: str | Path, name: str | None = None) -> Clip:
    """One AMASS file as a 30 fps clip on our humanoid, lifted so its lowest point is just above ground."""
    path = Path(path)
    aa, trans, fps = read_amass(path)
    q_smpl = rot.from_axis_angle(torch.as_tensor(aa, dtype=torch.float64))
    if abs(fps - FPS) > 1e-6:
        times = np.arange(len(trans)) / fps
        _, pos, quats = resample(times, FPS, {"trans": trans}, {"q": q_smpl.numpy()})
        trans, q_smpl = pos["trans"], torch.as_tensor(quats["q"])
    root_pos, root_quat, joint_q = _quats_to_hinges(q_smpl, torch.as_tensor(trans, dtype=torch.float64))
    return make_clip(
        name or path.stem, str(path), root_pos, root_quat, joint_q, fps=FPS, meta={"format": "amass", "source_fps": fps}
    )


def clip_smpl_rotations(clip: Clip) -> np.ndarray:
    """The clip's joint rotations back in SMPL's frame and order (T, 24, 4): the importer's inverse."""
    from farm_warp.motion.fk import local_rotations

    body_quat = torch.as_tensor(clip.body_quat, dtype=torch.float64)
    local_ours = local_rotations(body_quat)  # (T, 23, 4), our order
    out = torch.zeros(clip.num_frames, 24, 4, dtype=torch.float64)
    out[:, 0] = rot.multiply(body_quat[:, 0], rot.conjugate(_basis_quat()))
    out[:, list(sk.OURS_TO_SMPL[1:])] = ours_to_smpl_local(local_ours)
    return out.numpy()


def _is_library(path: Path) -> bool:
    from farm_warp.motion.library import MotionLibrary  # here only: it imports Warp

    return MotionLibrary.is_library_file(path)
