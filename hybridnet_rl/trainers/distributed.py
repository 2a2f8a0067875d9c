"""Data-parallel training under ``torchrun``: process group, rank 0, gradient all-reduce.

``torchrun --nproc_per_node N ...`` starts ``N`` copies of the training command with
``WORLD_SIZE``, ``RANK``, ``LOCAL_RANK``, ``MASTER_ADDR`` and ``MASTER_PORT`` set;
:func:`init_distributed` joins them into one process group (``gloo`` on the CPU, ``nccl`` on
CUDA). Rank ``r`` then collects block ``r`` of every step's problems (see
:class:`~hybridnet_rl.trainers.collector.EpisodeCollector`), the advantage is normalized with
statistics over all ranks, and :class:`AllReduceOptimizationStepper` averages the gradients
before they are clipped, so every rank applies the same update: ``N`` ranks of ``P`` problems
step like one process of ``N * P`` problems drawn as the same ``N`` blocks.
"""

from __future__ import annotations

import os

import torch
import torch.distributed as dist
from torch import nn
from torchrl.trainers import DefaultOptimizationStepper


def world_size() -> int:
    """Processes in the run (1 without a process group)."""
    return dist.get_world_size() if dist.is_available() and dist.is_initialized() else 1


def rank() -> int:
    """This process's rank (0 without a process group)."""
    return dist.get_rank() if dist.is_available() and dist.is_initialized() else 0


def launch_rank() -> int:
    """torchrun's ``RANK`` of this process (0 outside torchrun), known before the group exists."""
    return int(os.environ.get("RANK", "0"))


def is_main() -> bool:
    """Whether this process logs, validates and writes checkpoints (rank 0)."""
    return rank() == 0


def init_distributed(device: torch.device) -> torch.device:
    """Join torchrun's process group when ``WORLD_SIZE > 1``; returns this rank's device.

    On CUDA each rank takes GPU ``LOCAL_RANK`` unless ``device`` names an index. Without
    torchrun's variables (one process) nothing happens.
    """
    if int(os.environ.get("WORLD_SIZE", "1")) <= 1:
        return device
    if device.type == "cuda" and device.index is None:
        device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
    if device.type == "cuda":
        torch.cuda.set_device(device)
    if not dist.is_initialized():
        dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo")
    return device


def broadcast_parameters(module: nn.Module) -> None:
    """Give every rank rank 0's parameters and buffers (a no-op in one process)."""
    if world_size() == 1:
        return
    with torch.no_grad():
        for tensor in [*module.parameters(), *module.buffers()]:
            dist.broadcast(tensor.data, src=0)


def global_mean_std(values: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and unbiased std of ``values`` over the entries of every rank."""
    flat = values.reshape(-1)
    if world_size() == 1:
        return flat.mean(), flat.std()
    stats = torch.stack([flat.sum(), flat.pow(2).sum(), flat.new_tensor(float(flat.numel()))])
    dist.all_reduce(stats)
    total, squares, count = stats.unbind()
    mean = total / count
    var = (squares - count * mean.pow(2)) / (count - 1)
    return mean, var.clamp_min(0.0).sqrt()


def average_gradients(params: list[torch.Tensor]) -> None:
    """Average the gradients of ``params`` over the ranks, in one flat all-reduce."""
    grads = [p.grad for p in params if p.grad is not None]
    if world_size() == 1 or not grads:
        return
    flat = torch.cat([g.reshape(-1) for g in grads])
    dist.all_reduce(flat)
    flat /= world_size()
    offset = 0
    for g in grads:
        g.copy_(flat[offset : offset + g.numel()].view_as(g))
        offset += g.numel()


class AllReduceOptimizationStepper(DefaultOptimizationStepper):
    """torchrl's default stepper with the gradients averaged over ranks before clipping.

    Each rank's loss is the mean over its own episodes; with equal batches per rank the
    average of the ranks' gradients is the gradient of the mean over all episodes, and the
    clip norm applies to that (as in one process).
    """

    @staticmethod
    def _compute_and_clip_grad_norm(optimizer, clip_grad_norm, clip_norm) -> float:
        params = [p for group in optimizer.param_groups for p in group["params"]]
        average_gradients(params)
        return DefaultOptimizationStepper._compute_and_clip_grad_norm(
            optimizer, clip_grad_norm, clip_norm
        )
