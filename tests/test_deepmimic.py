"""The embedded default dataset: DeepMimic clips retargeted onto our humanoid."""

import numpy as np
import torch

from farm_warp import skeleton as sk
from farm_warp.motion import deepmimic as dm
from farm_warp.motion.clip import FPS, resample
from farm_warp.motion.fk import lowest_point


def _source_contacts(name: str) -> np.ndarray:
    skel = dm.parse_urdf()
    times, tracks = dm.read_clip(dm.DATA_DIR / f"humanoid3d_{name}.txt")
    quat_keys = [k for k, w in dm.ROW_LAYOUT if w == 4]
    lin_keys = [k for k, w in dm.ROW_LAYOUT if w != 4]
    _, lin, quats = resample(times, FPS, {k: tracks[k] for k in lin_keys}, {k: tracks[k] for k in quat_keys})
    pos, quat = dm.source_fk({**lin, **quats}, skel)
    return dm._source_contacts(pos, quat, skel, sk.leg_length("L") / dm.leg_length_source(skel)).numpy()


def test_all_fifteen_clips_with_the_source_timing(embedded_library):
    lib = embedded_library
    assert sorted(lib.names) == sorted(dm.CLIP_NAMES)
    assert lib.datasets == ["deepmimic"]
    for i, c in enumerate(lib.clips):
        times, _ = dm.read_clip(dm.DATA_DIR / f"humanoid3d_{c.name}.txt")
        assert c.fps == 30.0
        assert abs(c.duration - times[-1]) < 1.0 / 30.0, c.name
        assert np.isfinite(lib.clip_arrays(i)["body_pos"]).all()


def test_feet_stay_on_the_ground_where_the_source_feet_do(embedded_library):
    lib = embedded_library
    index = {n: i for i, n in enumerate(sk.BODY_NAMES)}
    for name in ("walk", "run", "kick", "spinkick", "backflip"):
        arr = lib.clip_arrays(lib.names.index(name))
        contacts = _source_contacts(name)
        pos = torch.as_tensor(arr["body_pos"], dtype=torch.float64)
        quat = torch.as_tensor(arr["body_quat"], dtype=torch.float64)
        for col, side in enumerate("LR"):
            foot = lowest_point(pos, quat, [index[f"{side}_Ankle"], index[f"{side}_Toe"]]).numpy()
            c = contacts[: len(foot), col]
            assert c.any(), f"{name}: the source foot {side} never touches the ground?"
            assert np.abs(foot[c]).max() < 0.03, (
                f"{name} {side}: stance foot {np.abs(foot[c]).max():.3f} m off the ground"
            )
            if (~c).any() and name in ("run", "backflip"):
                assert foot[~c].max() > 0.05, f"{name} {side}: the swing foot never lifts"
        assert lowest_point(pos, quat).min() > 0.0


def test_retargeting_is_cached(embedded_library):
    path = dm.default_library_path()
    assert path.exists()
    again = dm.default_library(progress=False)
    assert again.names == embedded_library.names
    assert np.array_equal(again._np["joint_q"], embedded_library._np["joint_q"])
