"""Data-parallel training on torch.distributed (NCCL on GPUs, gloo on CPU).

Launched with ``torchrun --nproc-per-node N -m farm_warp.train ...``: each process owns one
device, its own Newton world batch and its own motion-sampling stream (seed + rank); the
networks start identical and stay identical because every update averages gradients over
all ranks, and the normalisers and advantage statistics are computed over all ranks' data.
Rank 0 alone logs and checkpoints.
"""

from __future__ import annotations

import datetime
import os
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass
class Dist:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    # ------------------------------------------------------------------ collectives (no-ops alone)
    def all_reduce_sum(self, t: torch.Tensor) -> torch.Tensor:
        if self.enabled:
            dist.all_reduce(t, op=dist.ReduceOp.SUM)
        return t

    def average_gradients(self, params: list[torch.nn.Parameter]) -> None:
        """Average the gradients of ``params`` over all ranks, in one flattened all-reduce."""
        if not self.enabled:
            return
        grads = [p.grad if p.grad is not None else torch.zeros_like(p) for p in params]
        flat = torch.cat([g.reshape(-1) for g in grads])
        dist.all_reduce(flat, op=dist.ReduceOp.SUM)
        flat /= self.world_size
        offset = 0
        for p, g in zip(params, grads, strict=True):
            n = g.numel()
            if p.grad is None:
                p.grad = flat[offset : offset + n].view_as(p).clone()
            else:
                p.grad.copy_(flat[offset : offset + n].view_as(p))
            offset += n

    def broadcast_module(self, module: torch.nn.Module) -> None:
        """Rank 0's parameters and buffers everywhere (identical starting points)."""
        if not self.enabled:
            return
        for t in list(module.parameters()) + list(module.buffers()):
            dist.broadcast(t.data, src=0)

    def from_main(self, values: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Rank 0's named tensors on every rank, in one broadcast: every rank passes the same
        names, shapes and device (the other ranks' values are ignored)."""
        if not self.enabled:
            return values
        names = sorted(values)
        flat = torch.cat([values[k].double().reshape(-1) for k in names])
        dist.broadcast(flat, src=0)
        out, offset = {}, 0
        for k in names:
            n = values[k].numel()
            out[k] = flat[offset : offset + n].view(values[k].shape).to(values[k].dtype)
            offset += n
        return out

    def gather_to_main(self, obj):
        """A list of every rank's ``obj`` on rank 0 (None elsewhere)."""
        if not self.enabled:
            return [obj]
        out = [None] * self.world_size if self.is_main else None
        dist.gather_object(obj, out, dst=0)
        return out

    def barrier(self) -> None:
        if self.enabled:
            dist.barrier()


SINGLE = Dist()


def launched_by_torchrun() -> bool:
    return int(os.environ.get("WORLD_SIZE", "1")) > 1


def init_from_env(device: str | None) -> tuple[Dist, str | None]:
    """Join the process group torchrun set up; returns the Dist and this rank's device (outside
    torchrun, ``device`` as given: None still means "choose")."""
    if not launched_by_torchrun():
        return SINGLE, device
    rank, world = int(os.environ["RANK"]), int(os.environ["WORLD_SIZE"])
    local = int(os.environ.get("LOCAL_RANK", rank))
    want_cuda = (device or ("cuda" if torch.cuda.is_available() else "cpu")).startswith("cuda")
    if want_cuda:
        if torch.cuda.device_count() <= local:
            raise ValueError(f"rank {rank}: LOCAL_RANK {local} but only {torch.cuda.device_count()} CUDA devices")
        os.environ.setdefault("NCCL_NVLS_ENABLE", "0")  # NVLink multicast off (shared hosts)
        torch.cuda.set_device(local)
        backend, device = "nccl", f"cuda:{local}"
    else:
        backend, device = "gloo", "cpu"
    if not dist.is_initialized():
        dist.init_process_group(backend=backend, timeout=datetime.timedelta(minutes=10))
    return Dist(rank=rank, world_size=world, local_rank=local), device


def shutdown(d: Dist) -> None:
    if d.enabled and dist.is_initialized():
        dist.destroy_process_group()
