"""The plausibility checks: a real clip passes; a sunk, a floating and a jittering copy of it are
flagged, each for its own reason."""

import numpy as np
import pytest

from farm_warp.evaluation.plausibility import PlausibilityConfig, check_clips, reference_problems
from farm_warp.motion.clip import make_clip
from farm_warp.motion.library import MotionLibrary
from farm_warp.training.presets import make_config


def variant(library, name, new_name, lift=0.0, jitter=0.0):
    i = library.names.index(name)
    a = library.clip_arrays(i)
    frames = len(a["joint_q"])
    start = int(library.clip_start_np[i])
    root = library.frames["body_pos"][start : start + frames, 0].numpy().astype(np.float64).copy()
    quat = library.frames["body_quat"][start : start + frames, 0].numpy().astype(np.float64)
    joint_q = a["joint_q"].astype(np.float64).copy()
    root[:, 2] += lift
    if jitter:  # a new random pose every other frame: no body can follow it
        rng = np.random.default_rng(0)
        joint_q[1::2] += rng.uniform(-jitter, jitter, joint_q[1::2].shape)
    return make_clip(new_name, "test", root, quat, joint_q, ground=False)


@pytest.fixture(scope="module")
def checked(embedded_library):
    crawl = embedded_library.select(["crawl"])
    clips = [
        variant(crawl, "crawl", "crawl"),
        variant(crawl, "crawl", "sunk", lift=-0.1),
        variant(crawl, "crawl", "floating", lift=0.4),
        variant(crawl, "crawl", "jitter", jitter=1.5),
    ]
    library = MotionLibrary.from_clips(clips, dataset="test")
    checks = check_clips(library, make_config("base", "small").env, "cpu", PlausibilityConfig(), progress=False)
    return {c.name: c for c in checks}, library


def test_a_real_clip_is_plausible(checked):
    checks, _ = checked
    assert checks["crawl"].plausible, checks["crawl"].problems
    assert checks["crawl"].windows == 3


def test_broken_copies_are_flagged_for_their_reason(checked):
    checks, library = checked
    assert any("penetrates the ground by 9.5 cm" in p for p in checks["sunk"].problems), checks["sunk"].problems
    assert any(p.startswith("floats") for p in checks["floating"].problems), checks["floating"].problems
    assert any("PD replay loses the reference" in p for p in checks["jitter"].problems), checks["jitter"].problems
    assert not any("penetrates" in p or "floats" in p for p in reference_problems(library, 0, PlausibilityConfig()))
    # a clip shorter than the replay must hold is flagged by its length (the real clip is not)
    assert reference_problems(library, 0, PlausibilityConfig(min_hold_s=10.0)) == [
        f"lasts {library.durations[0]:.2f} s, less than the 10 s a replay must hold"
    ]
