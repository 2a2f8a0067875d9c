"""Tensors computed from a module's parameters alone, kept between calls while nothing trains.

The encoder fuses several projections into one matmul by concatenating their weights, and folds
attention vectors into them; the decoder fuses the selectors' projections of the same input.
Recomputing those products at every call costs more than the encoding of a 100-task problem
needs (a 2048 x 512 concatenation per HetGAT layer). While autograd records nothing, they depend
only on the parameters' values, so they are computed once per parameter version: an optimizer
step, ``load_state_dict`` or any in-place change bumps a parameter's ``_version``, a device move
makes new parameters, and either makes the next call recompute. With gradients enabled they are
always recomputed, so training sees the graph it always did.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import torch
from torch import nn

T = TypeVar("T")
_CACHE = "_parameter_products"


def parameter_products(module: nn.Module, name: str, compute: Callable[[], T]) -> T:
    """``compute()``, a function of ``module``'s parameters only, cached while grad is off.

    The cache lives on ``module``, one entry per ``name``, and holds the parameters it was
    computed from, so a replaced parameter is told apart by identity even where its memory is
    reused, and each one's version; tensors made in inference mode are kept apart from others
    (they cannot enter autograd later). Parameters created in inference mode have no version
    to tell a change by, so their products are always recomputed.
    """
    params = tuple(module.parameters())
    # parameters made in inference mode keep no version: they are never cached
    if torch.is_grad_enabled() or any(p.is_inference() for p in params):
        return compute()
    versions = (torch.is_inference_mode_enabled(), *(p._version for p in params))
    entries = module.__dict__.setdefault(_CACHE, {})
    cached = entries.get(name)
    fresh = (
        cached is not None
        and cached[1] == versions
        and len(cached[0]) == len(params)
        and all(a is b for a, b in zip(cached[0], params, strict=True))
    )
    if not fresh:
        cached = entries[name] = (params, versions, compute())
    return cached[2]
