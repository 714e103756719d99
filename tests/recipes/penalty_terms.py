"""docs/extending.md's reward-term recipe, as the document gives it: two penalties in one plugin
file, with no edit of the package. tests/test_env.py loads it through FARM_WARP_PLUGINS."""

import warp as wp

from farm_warp.kernels.rewards import Term, TrackingState, reward_term


def action_rate_reference(s):  # optional: the same measure in torch, which the tests check the kernel against
    return (s["actions"] - s["previous_actions"]).pow(2).sum(-1)


@reward_term("action_rate", Term(0.02), reference=action_rate_reference)
@wp.func
def action_rate(i: int, s: TrackingState) -> float:
    """|a_t - a_(t-1)|^2, a penalty (the previous actions are zero after a reset)."""
    e = float(0.0)
    for j in range(s.actions.shape[1]):
        d = s.actions[i, j] - s.previous_actions[i, j]
        e += d * d
    return e


@reward_term("hinge_speed", Term(1e-4, cap=1e4), reference=lambda s: s["hinge_qd"].pow(2).sum(-1))
@wp.func
def hinge_speed(i: int, s: TrackingState) -> float:
    """Sum of the squared hinge velocities, (rad/s)^2, a penalty."""
    e = float(0.0)
    for j in range(6, s.joint_qd.shape[1]):  # after the free root's 6 velocity coordinates
        e += s.joint_qd[i, j] * s.joint_qd[i, j]
    return e
