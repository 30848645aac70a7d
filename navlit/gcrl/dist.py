"""Workers: processes whose gradients are averaged with ``torch.distributed`` (gloo on CPU).

A *worker* is one process (one ``torch.distributed`` rank). It steps ``n_envs`` environments,
samples its own minibatch, computes gradients, and all workers average them before every Adam
step, so parameters stay identical everywhere (the reference HER code does the same with MPI).
With ``world_size = 1`` every function here is a no-op, so the same code runs in one process.
The same command scales to several machines through the usual ``MASTER_ADDR``/``MASTER_PORT``.
"""

from __future__ import annotations

import os
import socket

import numpy as np
import torch
import torch.distributed as tdist

__all__ = ["rank", "world_size", "init", "shutdown", "all_reduce_sum", "average_gradients",
           "broadcast_module", "free_port", "barrier"]


def _on() -> bool:
    return tdist.is_available() and tdist.is_initialized() and tdist.get_world_size() > 1


def rank() -> int:
    return tdist.get_rank() if tdist.is_available() and tdist.is_initialized() else 0


def world_size() -> int:
    return tdist.get_world_size() if tdist.is_available() and tdist.is_initialized() else 1


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def init(rank: int, world_size: int, port: int | None = None) -> None:
    """Join a gloo process group of ``world_size`` CPU workers (localhost unless
    ``MASTER_ADDR`` is set)."""
    if world_size < 1 or not (0 <= rank < world_size):
        raise ValueError(f"need 0 <= rank < world_size, got rank={rank!r}, world_size={world_size!r}")
    if world_size == 1:
        return
    os.environ.setdefault("MASTER_ADDR", "127.0.0.1")
    if port is not None:
        os.environ["MASTER_PORT"] = str(port)
    tdist.init_process_group("gloo", rank=rank, world_size=world_size)


def shutdown() -> None:
    if tdist.is_available() and tdist.is_initialized():
        tdist.destroy_process_group()


def barrier() -> None:
    if _on():
        tdist.barrier()


def all_reduce_sum(x: np.ndarray) -> np.ndarray:
    """Sum a float array over workers (identity with one worker)."""
    if not _on():
        return np.asarray(x, dtype=np.float64)
    t = torch.as_tensor(np.asarray(x, dtype=np.float64))
    tdist.all_reduce(t, op=tdist.ReduceOp.SUM)
    return t.numpy()


def average_gradients(module: torch.nn.Module) -> None:
    """Replace every gradient by its mean over workers (one flat all-reduce)."""
    if not _on():
        return
    grads = [p.grad for p in module.parameters() if p.grad is not None]
    flat = torch.cat([g.reshape(-1) for g in grads])
    tdist.all_reduce(flat, op=tdist.ReduceOp.SUM)
    flat /= tdist.get_world_size()
    i = 0
    for g in grads:
        g.copy_(flat[i: i + g.numel()].view_as(g))
        i += g.numel()


def broadcast_module(module: torch.nn.Module, src: int = 0) -> None:
    """Copy the parameters of worker ``src`` to every worker."""
    if not _on():
        return
    for p in module.state_dict().values():
        tdist.broadcast(p, src)
