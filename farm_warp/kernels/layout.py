"""The observation layout (sizes and offsets), free of Warp: configs, the policy and the
update benchmark size their tensors from it without importing the kernels."""

NUM_BODIES = 24
SELF_DIM = 1 + 3 * (NUM_BODIES - 1) + 6 * NUM_BODIES + 3 * NUM_BODIES + 3 * NUM_BODIES  # 358
TARGET_BODY_FEATURES = 18
TARGET_DIM = TARGET_BODY_FEATURES * NUM_BODIES + 1  # 433
# Offsets of each block in the self observation.
SELF_POS, SELF_ROT, SELF_LIN, SELF_ANG = 1, 70, 214, 286
