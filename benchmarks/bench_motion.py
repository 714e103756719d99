"""Reference sampling: the Warp kernel against the same computation in torch.

    python benchmarks/bench_motion.py                  # N = 4096 envs, K = 15 frames
    python benchmarks/bench_motion.py --device cpu --envs 256

One JSON line per implementation: time per call, the bytes each call must move (two
stored frames read and one interpolated frame written per env, frame and body), the
achieved bandwidth, and on GPU the share of the card's bandwidth (nominal from its
datasheet, and measured with a device-to-device copy).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import default_device, device_name, emit, timed  # noqa: E402

from farm_warp import skeleton as sk  # noqa: E402
from farm_warp.motion.library import FRAME_ARRAYS, ClipInfo, MotionLibrary  # noqa: E402
from farm_warp.motion.reference import ReferenceSampler  # noqa: E402
from farm_warp.utils.cli import Parser  # noqa: E402

NOMINAL_TB_S = {"H100 80GB HBM3": 3.35, "H100 PCIe": 2.0, "H100 NVL": 3.9, "H200": 4.8, "A100": 2.0}
FLOATS_PER_BODY = 3 + 4 + 3 + 3  # position, rotation, linear and angular velocity


def synthetic_library(device: str, clips: int = 64, frames: int = 300) -> MotionLibrary:
    rng = np.random.default_rng(0)
    total = clips * frames
    data = {k: rng.normal(size=(total, *s)).astype(np.float32) for k, s in FRAME_ARRAYS.items()}
    q = data["body_quat"]
    data["body_quat"] = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return MotionLibrary(data, [ClipInfo(f"c{i}", "synthetic", "bench", frames, 30.0) for i in range(clips)], device)


def torch_sampler(lib: MotionLibrary, clip, time, speed, k_frames: int, dt: float):
    """The kernel's computation in vectorised torch (gather, lerp, slerp)."""
    f = lib.frames
    start = torch.as_tensor(lib.clip_start_np, device=clip.device).long()
    count = torch.as_tensor(lib.clip_frames_np, device=clip.device).long()
    k = torch.arange(k_frames, device=clip.device, dtype=time.dtype)
    n = count[clip]
    duration = (n - 1).to(time.dtype) / 30.0
    t = torch.minimum(time[:, None] + k[None] * dt * speed[:, None], duration[:, None])
    fr = t * 30.0
    f0 = torch.minimum(fr.floor().long(), (n - 2)[:, None])
    a = (fr - f0)[..., None, None]
    g0 = start[clip][:, None] + f0
    g1 = g0 + 1
    pos = torch.lerp(f["body_pos"][g0], f["body_pos"][g1], a)
    lin = torch.lerp(f["body_lin_vel"][g0], f["body_lin_vel"][g1], a) * speed[:, None, None, None]
    ang = torch.lerp(f["body_ang_vel"][g0], f["body_ang_vel"][g1], a) * speed[:, None, None, None]
    q0, q1 = f["body_quat"][g0], f["body_quat"][g1]
    d = (q0 * q1).sum(-1, keepdim=True)
    q1 = torch.where(d < 0, -q1, q1)
    theta = torch.acos(d.abs().clamp(max=1.0))
    s = torch.sin(theta).clamp_min(1e-6)
    quat = (torch.sin((1 - a) * theta) * q0 + torch.sin(a * theta) * q1) / s
    return pos, quat, lin, ang


def copy_bandwidth(device: str) -> float:
    x = torch.empty(256 * 2**20, dtype=torch.uint8, device=device)
    y = torch.empty_like(x)
    sec = timed(lambda: y.copy_(x), 20, device, warmup=3)
    return 2 * x.numel() / sec / 1e12


def main(argv: list[str] | None = None) -> None:
    parser = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default=default_device())
    parser.add_argument("--envs", type=int, default=4096)
    parser.add_argument("--frames", type=int, default=15, help="K future frames per env")
    parser.add_argument("--repeats", type=int, default=None)
    args = parser.parse_args(argv)
    gpu = args.device.startswith("cuda")
    repeats = args.repeats or (200 if gpu else 5)
    lib = synthetic_library(args.device)
    tdev = lib.frames["body_pos"].device
    g = torch.Generator(device="cpu").manual_seed(0)
    clip = torch.randint(0, lib.num_clips, (args.envs,), generator=g).to(tdev)
    time = (torch.rand(args.envs, generator=g) * 9.0).to(tdev)
    speed = (1.0 + 0.5 * torch.rand(args.envs, generator=g)).to(tdev)
    sampler = ReferenceSampler(lib, args.envs, args.frames, dt=1 / 30)
    wclip, wtime, wspeed = (wp.from_torch(x.contiguous()) for x in (clip.int(), time, speed))
    elements = args.envs * args.frames * sk.NUM_BODIES
    bytes_moved = elements * FLOATS_PER_BODY * 4 * 3  # two frames read, one written
    common = {
        "bench": "motion_sampling",
        "device": args.device,
        "device_name": device_name(args.device),
        "envs": args.envs,
        "frames": args.frames,
        "bytes_per_call": bytes_moved,
    }
    peak = measured = None
    if gpu:
        name = device_name(args.device)
        peak = next((v for k, v in NOMINAL_TB_S.items() if k in name), None)
        measured = copy_bandwidth(args.device)
    results = {}
    for impl, fn in (
        ("warp", lambda: sampler.sample(wclip, wtime, wspeed)),
        ("torch", lambda: torch_sampler(lib, clip, time, speed, args.frames, 1 / 30)),
    ):
        sec = timed(fn, repeats, args.device, warmup=3)
        results[impl] = sec
        tb_s = bytes_moved / sec / 1e12
        record = {**common, "impl": impl, "ms_per_call": round(sec * 1e3, 4), "achieved_TB_s": round(tb_s, 4)}
        if gpu:
            record["nominal_peak_TB_s"] = peak
            record["measured_copy_TB_s"] = round(measured, 3)
            if peak:
                record["share_of_nominal_peak"] = round(tb_s / peak, 3)
            record["share_of_measured_copy"] = round(tb_s / measured, 3)
        emit(record)
    # the two implementations agree
    sampler.sample(wclip, wtime, wspeed)
    pos, quat, _, _ = torch_sampler(lib, clip, time, speed, args.frames, 1 / 30)
    err = (sampler.torch["pos"] - pos).abs().max().item()
    emit(
        {
            **common,
            "impl": "ratio",
            "torch_over_warp": round(results["torch"] / results["warp"], 2),
            "max_abs_pos_diff": err,
        }
    )


if __name__ == "__main__":
    main()
