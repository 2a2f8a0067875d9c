"""The dense HetGAT encoder (its agreement with PyG: ``test_hetgat_pyg.py``)."""

from __future__ import annotations

import numpy as np
import torch

from hybridnet_rl.policies.graph import OBS_KEYS, build_graph, initial_distances
from hybridnet_rl.policies.hetgat import HetGATEncoder
from hybridnet_rl.problem.spec import ProblemSpec, problem_batch


def random_specs(sizes, seed=0, agents=4):
    rng = np.random.default_rng(seed)
    specs = []
    for n in sizes:
        dur = rng.integers(15, 101, size=(n, agents)).astype(float)
        deadline = np.where(rng.random(n) < 0.3, rng.integers(60, 400, size=n), np.inf)
        waits = [(i, j, 3) for i in range(n) for j in range(i) if rng.random() < 0.2]
        specs.append(
            ProblemSpec(dur, deadline, np.array(waits).reshape(-1, 3), np.arange(agents) > 1)
        )
    return specs


def test_encoder_shapes_and_gradients():
    td = problem_batch(random_specs([4, 6], seed=3))
    obs = {k: td[k] for k in OBS_KEYS}
    encoder = HetGATEncoder(hidden_dim=64, out_dim=64, num_heads=2)
    out = encoder(build_graph(obs, initial_distances(obs)))
    assert out["task"].shape == (2, 8, 64)
    assert out["agent"].shape == (2, 4, 64)
    assert out["state"].shape == (2, 1, 64)
    sum(v.sum() for v in out.values()).backward()
    grads = [p.grad for p in encoder.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
