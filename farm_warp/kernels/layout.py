"""The observation layout (sizes and offsets), free of Warp: the configs and the update benchmark
size their tensors from it without importing the kernels (kernels/observations.py writes it)."""

from farm_warp.skeleton import NUM_BODIES

# Self: root height (1), non-root body positions (3 each), rotations as tangent/normal (6 each),
# linear and angular velocities (3 each).
SELF_POS = 1
SELF_ROT = SELF_POS + 3 * (NUM_BODIES - 1)  # 70
SELF_LIN = SELF_ROT + 6 * NUM_BODIES  # 214
SELF_ANG = SELF_LIN + 3 * NUM_BODIES  # 286
SELF_DIM = SELF_ANG + 3 * NUM_BODIES  # 358
# Targets, per future frame: 18 features per body, then the frame's time ahead.
TARGET_BODY_FEATURES = 18
TARGET_DIM = TARGET_BODY_FEATURES * NUM_BODIES + 1  # 433
