"""Plain torch versions of the env's observation and reward kernels (the tests' ground truth;
benchmarks/bench_env.py also times them, eager and compiled)."""

from __future__ import annotations

import torch

from farm_warp.motion import rotations as rot


def yaw_quat(q: torch.Tensor) -> torch.Tensor:
    """The heading: rotation about z by the yaw of q's forward (x) axis."""
    fwd = rot.rotate(q, torch.tensor([1.0, 0.0, 0.0], dtype=q.dtype, device=q.device).expand_as(q[..., :3]))
    return rot.axis_quat(2, torch.atan2(fwd[..., 1], fwd[..., 0]))


def tan_norm(q: torch.Tensor) -> torch.Tensor:
    """6-vector: the rotated x (tangent) and z (normal) axes, a continuous rotation encoding."""
    ex = torch.tensor([1.0, 0.0, 0.0], dtype=q.dtype, device=q.device).expand_as(q[..., :3])
    ez = torch.tensor([0.0, 0.0, 1.0], dtype=q.dtype, device=q.device).expand_as(q[..., :3])
    return torch.cat([rot.rotate(q, ex), rot.rotate(q, ez)], dim=-1)


def _heading_inv(root_quat: torch.Tensor) -> torch.Tensor:
    return rot.conjugate(yaw_quat(root_quat))


def self_obs(body_pos, body_quat, body_lin_vel, body_ang_vel, ground_height=None):
    """(N, 24, ...) -> (N, 358)."""
    n, nb = body_pos.shape[:2]
    h_inv = _heading_inv(body_quat[:, 0])[:, None].expand(n, nb, 4)
    root = body_pos[:, 0]
    height = root[:, 2:3] - (0.0 if ground_height is None else ground_height(root[:, 0], root[:, 1])[:, None])
    local_pos = rot.rotate(h_inv[:, 1:], body_pos[:, 1:] - root[:, None])
    rots = tan_norm(rot.multiply(h_inv, body_quat))
    lin = rot.rotate(h_inv, body_lin_vel)
    ang = rot.rotate(h_inv, body_ang_vel)
    return torch.cat([height, local_pos.flatten(1), rots.flatten(1), lin.flatten(1), ang.flatten(1)], dim=1)


def target_obs(body_pos, body_quat, ref_pos, ref_quat, ref_time, now_time, speed):
    """Sim (N, 24, ...), reference frames (N, K, 24, ...) -> (N, K, 433)."""
    n, k, nb = ref_pos.shape[:3]
    heading = yaw_quat(body_quat[:, 0])[:, None, None].expand(n, k, nb, 4)
    h_inv = rot.conjugate(heading)
    pos = body_pos[:, None].expand(n, k, nb, 3)
    quat = body_quat[:, None].expand(n, k, nb, 4)
    root = body_pos[:, 0][:, None, None].expand(n, k, nb, 3)
    rel_body = rot.rotate(h_inv, ref_pos - pos)
    rel_root = rot.rotate(h_inv, ref_pos - root)
    diff = rot.multiply(rot.multiply(h_inv, rot.multiply(ref_quat, rot.conjugate(quat))), heading)
    local = rot.multiply(h_inv, ref_quat)
    per_body = torch.cat([rel_body, rel_root, tan_norm(diff), tan_norm(local)], dim=-1)  # (N, K, 24, 18)
    time_feature = ((ref_time - now_time[:, None]) / speed[:, None])[..., None]
    return torch.cat([per_body.flatten(2), time_feature], dim=-1)


def terrain_obs(body_pos, body_quat, points: int, spacing: float, ground_height=None):
    n = body_pos.shape[0]
    half = 0.5 * (points - 1)
    r, c = torch.meshgrid(torch.arange(points), torch.arange(points), indexing="ij")
    local = torch.stack([(r - half) * spacing, (c - half) * spacing, torch.zeros_like(r, dtype=torch.float32)], -1)
    local = local.reshape(1, -1, 3).to(body_pos).expand(n, -1, 3)
    heading = yaw_quat(body_quat[:, 0])[:, None].expand(n, points * points, 4)
    p = body_pos[:, 0][:, None] + rot.rotate(heading, local)
    h = torch.zeros_like(p[..., 0]) if ground_height is None else ground_height(p[..., 0], p[..., 1])
    return body_pos[:, 0, 2:3] - h


def mpjpe_global(sim: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    """(..., 24, 3) -> (...): mean over the bodies of |sim - ref|, m."""
    return (sim - ref).norm(dim=-1).mean(dim=-1)


def mpjpe_local(sim: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    """The same after subtracting each pose's root."""
    return ((sim - sim[..., :1, :]) - (ref - ref[..., :1, :])).norm(dim=-1).mean(dim=-1)


def torch_state(env, previous_actions: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """The env's TrackingState (kernels/rewards.py) as torch tensors, (N, ...) each, the bodies
    (N, 24, ...), the hinges alone as hinge_q / hinge_qd (N, 69) and ref_hinge_q / ref_hinge_qd:
    what a term's torch reference reads. ``previous_actions``: the actions of the
    step before (zero after a reset), which the test keeps itself."""
    a, now = env.art, {k: v[:, 0] for k, v in env.now.torch.items() if k != "time"}
    state = {
        "joint_q": torch.cat([a.root_pos, a.root_quat, a.joint_q], 1),  # (N, 76) as TrackingState.joint_q
        "body_pos": a.body_pos.clone(),
        "body_quat": a.body_quat.clone(),
        "body_lin_vel": a.body_lin_vel.clone(),
        "body_ang_vel": a.body_ang_vel.clone(),
        "hinge_q": a.joint_q.clone(),
        "hinge_qd": a.joint_qd.clone(),
        "ref_pos": now["pos"],
        "ref_quat": now["quat"],
        "ref_lin_vel": now["lin_vel"],
        "ref_ang_vel": now["ang_vel"],
        "ref_hinge_q": env.reference.torch["joint_q"].clone(),
        "ref_hinge_qd": env.reference.torch["joint_qd"].clone(),
        "actions": a.actions.clone(),
        "previous_actions": torch.zeros_like(a.actions) if previous_actions is None else previous_actions,
        "power": a.power.clone(),
        "episode_step": env.info["step"].clone(),
    }
    return state


BUILT_IN = {  # the built-in terms' measures, written apart from the kernels
    "pos": lambda s: (s["body_pos"] - s["ref_pos"]).pow(2).sum(-1).mean(-1),
    "rot": lambda s: rot.angle_between(s["body_quat"], s["ref_quat"]).pow(2).mean(-1),
    "vel": lambda s: (s["body_lin_vel"] - s["ref_lin_vel"]).pow(2).sum(-1).mean(-1),
    "ang_vel": lambda s: (s["body_ang_vel"] - s["ref_ang_vel"]).pow(2).sum(-1).mean(-1),
    "root_height": lambda s: (s["body_pos"][:, 0, 2] - s["ref_pos"][:, 0, 2]).pow(2),
    "power": lambda s: s["power"],
}


def reward(state: dict[str, torch.Tensor], cfg, unchecked: torch.Tensor | None = None):
    """A TrackingState (``torch_state``) -> reward (N,), terms (N, T), mpjpe_g, mpjpe_l, max error,
    and the names of the terms it measured. Each term of the table ``cfg`` (a RewardConfig) is
    measured by BUILT_IN or by its registered torch ``reference`` (env/reward_terms.py); a term with
    neither takes its column from ``unchecked`` (the kernel's own, which this cannot check)."""
    from farm_warp.env.reward_terms import REWARD_TERMS

    columns, checked = [], []
    for i, (name, t) in enumerate(cfg.terms().items()):
        measure = BUILT_IN.get(name) or REWARD_TERMS[name].reference
        if measure is None:
            if unchecked is None:
                raise ValueError(f"reward term {name!r} has no torch reference: pass the kernel's columns as unchecked")
            columns.append(unchecked[:, i])
            continue
        e = measure(state)
        if t.scale is not None:
            r = t.weight * torch.exp(-t.scale * e)
        else:
            r = -t.weight * (e if t.cap is None else torch.where(e > t.cap, torch.full_like(e, t.cap), e))
        counts = (state["episode_step"] > t.free_steps) | (t.free_steps == 0)
        columns.append(torch.where(counts, r, torch.zeros_like(r)))
        checked.append(name)
    terms = torch.stack(columns, dim=1)
    body_pos, ref_pos = state["body_pos"], state["ref_pos"]
    dist = (body_pos - ref_pos).norm(dim=-1)
    return terms.sum(1), terms, mpjpe_global(body_pos, ref_pos), mpjpe_local(body_pos, ref_pos), dist.amax(-1), checked
