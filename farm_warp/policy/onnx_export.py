"""ONNX export of the deployed actor (see deploy.py), with what a runtime needs to use it.

The model's metadata (``farm_warp`` key, JSON) says how actions become PD targets: absolute
targets q* = action_scale * a, or residual targets around the reference,
q* = q_ref(t + dt v) + (kd / kp) qd_ref(t + dt v) + action_scale * a, plus the control rate,
the observation layout and the PD gains.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import torch

from farm_warp import skeleton as sk
from farm_warp.policy.actor_critic import OBS_KEYS, ActorCritic
from farm_warp.policy.deploy import DeployedActor
from farm_warp.utils.io import atomic_path

OPSET = 18


def export_onnx(policy: ActorCritic, path: str | Path, metadata: dict) -> Path:
    try:
        import onnx
    except ImportError:
        raise ValueError("ONNX export needs the onnx package: pip install 'farm_warp[export]'") from None
    actor = DeployedActor(policy.cpu()).eval()
    k, target_dim = policy.obs_shapes["targets"]
    example = (
        torch.zeros(2, *policy.obs_shapes["self"]),
        torch.zeros(2, k, target_dim),
        torch.zeros(2, *policy.obs_shapes["terrain"]),
    )
    outputs = list(actor.outputs)
    path = Path(path)
    with atomic_path(path, suffix=".onnx") as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the exporter's notes on tracing; the test checks the numbers
        torch.onnx.export(
            actor,
            example,
            str(tmp),
            input_names=list(OBS_KEYS),
            output_names=outputs,
            dynamic_axes={name: {0: "batch"} for name in (*OBS_KEYS, *outputs)},
            opset_version=OPSET,
            dynamo=False,
        )
        model = onnx.load(str(tmp))
        entry = model.metadata_props.add()
        entry.key, entry.value = "farm_warp", json.dumps(metadata)
        onnx.save(model, str(tmp))
    return path


def deployment_metadata(cfg, obs_shapes: dict, outputs: tuple[str, ...]) -> dict:
    """The action mapping, the observation layout and the outputs (the kind's ``Actor.outputs``)
    of a checkpoint's config (TrainConfig)."""
    dofs = sk.dof_arrays()
    return {
        "format": "farm_warp.onnx/1",
        "inputs": {k: [None, *obs_shapes[k]] for k in OBS_KEYS},
        "policy_kind": cfg.policy.kind,
        "outputs": list(outputs),
        "control_hz": cfg.env.sim.control_hz,
        "residual_actions": cfg.env.residual_actions,
        "action_scale": cfg.env.sim.action_scale,
        "action_offset": cfg.env.sim.action_offset,
        "joint_names": sk.joint_names(),
        "kp": dofs["stiffness"].tolist(),
        "kd": dofs["damping"].tolist(),
        "future_frames": cfg.env.future_frames,
    }
