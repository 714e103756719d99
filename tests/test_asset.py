"""The committed humanoid asset is the generator's output and has the stated physical facts."""

import mujoco
import numpy as np
import pytest

from farm_warp import skeleton as sk
from farm_warp.articulation.humanoid import standing_height
from farm_warp.assets.generate import ASSET_PATH, generate


def test_committed_asset_equals_generator_output():
    assert ASSET_PATH.read_text() == generate(), "run `python -m farm_warp.assets.generate` and commit the result"


def test_skeleton_orders_and_mapping_are_consistent():
    assert len(sk.BODY_NAMES) == len(sk.SMPL_NAMES) == 24
    assert sorted(sk.BODY_NAMES) == sorted(sk.SMPL_NAMES)
    for ours, name in enumerate(sk.BODY_NAMES):
        smpl = sk.OURS_TO_SMPL[ours]
        assert sk.SMPL_NAMES[smpl] == name and sk.SMPL_TO_OURS[smpl] == ours
        # parents agree between the two orders, and come first in depth-first order
        p_smpl = sk.SMPL_PARENTS[smpl]
        p_ours = sk.PARENTS[ours]
        assert (p_ours == -1) == (p_smpl == -1)
        if p_ours >= 0:
            assert sk.BODY_NAMES[p_ours] == sk.SMPL_NAMES[p_smpl] and p_ours < ours


def test_the_zero_pose_lowest_point_is_the_forward_kinematics_one():
    """skeleton.py sums offsets (identity rotations); the torch FK and shapes must agree."""
    import torch

    from farm_warp.motion.fk import forward_kinematics, lowest_point

    d = torch.float64
    pos, quat = forward_kinematics(
        torch.zeros(3, dtype=d), torch.tensor([0.0, 0, 0, 1], dtype=d), torch.zeros(69, dtype=d)
    )
    assert sk.zero_pose_lowest_point() == pytest.approx(float(lowest_point(pos, quat)), abs=1e-12)
    assert -1.0 < sk.zero_pose_lowest_point() < -0.8  # the soles, about 0.9 m below the pelvis


def test_mujoco_model_facts():
    m = mujoco.MjModel.from_xml_path(str(ASSET_PATH))
    assert m.nbody == 25 and m.nu == 69 and m.nq == 76 and m.nv == 75
    assert 60.0 < m.body_mass.sum() < 66.0  # "near 63 kg"
    names = [m.body(i).name for i in range(1, m.nbody)]
    assert names == list(sk.BODY_NAMES)
    hinge = [m.joint(i).name for i in range(1, m.njnt)]
    assert hinge == sk.joint_names()
    assert np.allclose(m.dof_armature[6:], 0.02)
    assert np.allclose(m.jnt_actfrcrange[1:], [-500.0, 500.0])
    shoulder = m.joint("L_Shoulder_x").id
    assert np.allclose(m.jnt_range[shoulder], np.deg2rad([-720, 720]))
    assert np.allclose(m.jnt_range[m.joint("L_Knee_y").id], np.deg2rad([-180, 180]))
    act = m.actuator("L_Hand_z")
    assert act.gainprm[0] == 300.0 and act.biasprm[2] == -30.0
    assert m.actuator("Spine_x").gainprm[0] == 1000.0
    thigh = m.geom("L_Hip")
    assert thigh.type == mujoco.mjtGeom.mjGEOM_CAPSULE and np.isclose(thigh.size[0], 0.0615)


def test_zero_pose_has_no_self_contact_and_stands_on_its_soles():
    m = mujoco.MjModel.from_xml_path(str(ASSET_PATH))
    d = mujoco.MjData(m)
    d.qpos[2] = standing_height(clearance=-0.001)  # soles 1 mm into the floor
    mujoco.mj_forward(m, d)
    pairs = {(m.geom(c.geom1).name, m.geom(c.geom2).name) for c in d.contact[: d.ncon]}
    assert pairs, "the soles should touch the floor"
    assert all("floor" in p for p in pairs), f"self-contacts in the zero pose: {pairs}"
    touching = {b for p in pairs for b in p if b != "floor"}
    assert touching <= {"L_Ankle", "L_Toe", "R_Ankle", "R_Toe"}
