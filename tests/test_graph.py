"""The heterogeneous graph: STN distances, features, edge counts, PyG export."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.sparse.csgraph import NegativeCycleError, csgraph_from_dense
from scipy.sparse.csgraph import floyd_warshall as scipy_fw

from hybridnet_rl.policies.graph import (
    NODE_DIMS,
    OBS_KEYS,
    build_graph,
    initial_distances,
    to_heterodata,
)
from hybridnet_rl.policies.stn import (
    distance_floor,
    finish_node,
    floyd_warshall,
    schedule_pair,
    start_node,
    stn_weights,
)
from hybridnet_rl.problem.io import load_data
from hybridnet_rl.problem.spec import ProblemSpec, problem_batch


def random_specs(sizes, seed=0, agents=4, humans=2):
    rng = np.random.default_rng(seed)
    specs = []
    for n in sizes:
        dur = rng.integers(15, 101, size=(n, agents)).astype(float)
        deadline = np.where(rng.random(n) < 0.3, rng.integers(60, 5 * n * 20, size=n), np.inf)
        waits = [
            (i, j, int(rng.integers(1, 11)))
            for i in range(n)
            for j in range(i)
            if rng.random() < 0.2
        ]
        is_human = np.arange(agents) >= agents - humans
        specs.append(ProblemSpec(dur, deadline, np.array(waits).reshape(-1, 3), is_human))
    return specs


def obs_of(td):
    return {k: td[k] for k in OBS_KEYS}


def weights_of(td, key="estimated_durations"):
    return stn_weights(td, td[key])


def scipy_distances(w: np.ndarray) -> np.ndarray:
    return scipy_fw(csgraph_from_dense(w, null_value=np.inf), directed=True)


@pytest.mark.parametrize("source", ["reference", "random"])
def test_floyd_warshall_matches_scipy(source):
    specs = (
        load_data("paper:small", limit=6) if source == "reference" else random_specs([5, 12, 8], 1)
    )
    td = problem_batch(specs)
    w = weights_of(td)
    dist = floyd_warshall(w)
    checked = 0
    for b in range(len(specs)):
        try:
            ref = scipy_distances(w[b].double().numpy())
        except NegativeCycleError:  # inconsistent network: a negative diagonal says so
            assert (torch.diagonal(dist[b]) < 0).any()
            continue
        np.testing.assert_allclose(dist[b].numpy(), ref, rtol=0, atol=1e-3)
        checked += 1
    assert checked >= 2


def _clamped_floyd_warshall(weights: torch.Tensor) -> torch.Tensor:
    """The clamp at every step, as ``floyd_warshall`` was written before it skipped it."""
    dist, lower = weights.clone(), distance_floor(weights)
    for k in range(dist.shape[-1]):
        dist = torch.maximum(
            torch.minimum(dist, dist[:, :, k : k + 1] + dist[:, k : k + 1, :]), lower
        )
    return dist


def test_floyd_warshall_equals_the_clamp_at_every_step():
    td = problem_batch(random_specs([5, 12, 8], 1))
    w = weights_of(td)
    assert torch.equal(floyd_warshall(w), _clamped_floyd_warshall(w))
    # an inconsistent network (task 0 lasts 10 but must finish by 5): a negative diagonal, and
    # as the cycle's -5 is far above the floor, the clamp does not act
    spec = ProblemSpec(np.full((3, 2), 10.0), np.array([5, np.inf, np.inf]))
    w = weights_of(problem_batch([spec]))
    dist = floyd_warshall(w)
    assert (torch.diagonal(dist, dim1=1, dim2=2) < 0).any()
    assert torch.equal(dist, _clamped_floyd_warshall(w))
    # every edge -1: paths through the cycles double in length at each step, past the floor
    w = torch.full((2, 12, 12), -1.0)
    w[1] = torch.where(
        torch.rand(12, 12, generator=torch.Generator().manual_seed(0)) < 0.5, 1.0, w[1]
    )
    dist = floyd_warshall(w)
    assert (dist == distance_floor(w)).any()
    assert torch.equal(dist, _clamped_floyd_warshall(w))


def test_reference_half_graph_values():
    # Values quoted from the reference (docs/reference-semantics.md §4.1), file durations.
    td = problem_batch(load_data("paper:small", limit=1))
    dist = floyd_warshall(weights_of(td, "file_durations"))[0]
    assert dist[0, 1] == 524  # d(s000, f000) = horizon
    assert dist[1, 0] == -66  # d(f000, s000)
    assert dist[start_node(9), start_node(0)] == -24  # d(s010, s001)
    assert dist[0, start_node(0)] == 458  # d(s000, s001)
    g = build_graph(obs_of(td), floyd_warshall(weights_of(td)))
    assert int(g.adj["temporal"][0].sum()) == 144  # (N + 2)^2 for N = 10


def _random_schedule(td, seed):
    gen = torch.Generator().manual_seed(seed)
    b, n = td["task_mask"].shape
    m = td["agent_mask"].shape[1]
    rows = []
    for i in range(b):
        nt = int(td["task_mask"][i].sum())
        order = torch.randperm(nt, generator=gen)
        agents = torch.randint(0, m, (nt,), generator=gen)
        rows.append(torch.stack([order, agents], -1))
    return rows


def test_incremental_update_equals_recomputation():
    td = problem_batch(random_specs([6, 9, 4], seed=3))
    b, n = td["task_mask"].shape
    est = td["estimated_durations"]
    w = weights_of(td)
    dist = floyd_warshall(w)
    lower = distance_floor(w)
    last = torch.full((b, est.shape[2]), -1)
    rows = _random_schedule(td, 0)
    for step in range(n):
        task = torch.tensor([int(r[step, 0]) if step < len(r) else -1 for r in rows])
        agent = torch.tensor([int(r[step, 1]) if step < len(r) else 0 for r in rows])
        d = est[torch.arange(b), task.clamp(min=0), agent]
        prev = last.gather(1, agent[:, None]).squeeze(1)
        dist = schedule_pair(dist, task, d, prev, lower)
        for i in range(b):
            t = int(task[i])
            if t < 0:
                continue
            s, f = start_node(t), finish_node(t, n)
            w[i, s, f], w[i, f, s] = d[i], -d[i]
            if prev[i] >= 0:
                pf = finish_node(int(prev[i]), n)
                w[i, s, pf] = min(float(w[i, s, pf]), 0.0)
            last[i, agent[i]] = t
    full = floyd_warshall(w)
    consistent = (torch.diagonal(full, dim1=1, dim2=2) >= 0).all(-1)
    assert consistent.any()
    torch.testing.assert_close(dist[consistent], full[consistent])


def test_edge_counts_and_features_partial_schedule():
    td = problem_batch(random_specs([7], seed=5))
    n, m = 7, 4
    assigned = torch.tensor([[2, -1, 0, -1, -1, 2, -1]])
    g = build_graph(obs_of(td), initial_distances(obs_of(td)), assigned)
    scheduled, unscheduled = 3, 4
    counts = {rel: int(a.sum()) for rel, a in g.adj.items()}
    assert counts == {
        "temporal": (n + 2) ** 2,
        "assigned_to": 2 * m + scheduled,
        "take_time": unscheduled * m,
        "use_time": unscheduled * m,
        "com": m * m,
        "tin": n + 2,
        "win": m,
        "sin": 1,
    }
    for kind, dim in NODE_DIMS.items():
        assert g.x[kind].shape[-1] == dim
    est = td["estimated_durations"][0].numpy()
    scale = est.mean()
    x = g.x["task"][0].numpy()
    # unscheduled task 1: flags, min, range, mean, population std
    d1 = est[1] / scale
    np.testing.assert_allclose(
        x[2 + 1, :7], [0, 1, 0, d1.min(), np.ptp(d1), d1.mean(), d1.std()], rtol=1e-5
    )
    # scheduled task 0 on agent 2: [1, 0, 0, d, 0, d, 0]
    d0 = est[0, 2] / scale
    np.testing.assert_allclose(x[2 + 0, :7], [1, 0, 0, d0, 0, d0, 0], rtol=1e-5)
    np.testing.assert_allclose(x[:2], [[1, 0, 1, 0, 0, 0, 0, 0]] * 2)
    agent = g.x["agent"][0].numpy()
    np.testing.assert_allclose(agent[:, 0], [1 / n, 0, 2 / n, 0], rtol=1e-6)
    np.testing.assert_allclose(agent[2, 1], (est[0, 2] + est[5, 2]) / (scale * n), rtol=1e-5)
    np.testing.assert_allclose(agent[:, 2], [0, 0, 1, 1])
    np.testing.assert_allclose(g.x["state"][0, 0], [3 / n, 1 / n, 1 / m, 0.5], rtol=1e-6)
    # take_time features: duration, log1p(repetitions), estimator std (humans only)
    take = g.edge_attr["take_time"][0]
    np.testing.assert_allclose(take[3, 2 + 1].numpy(), [est[1, 3] / scale, 0, 15 / scale], 1e-5)
    np.testing.assert_allclose(take[0, 2 + 1].numpy(), [est[1, 0] / scale, 0, 0], 1e-5)
    assert (take[:, 2 + 0] == 0).all()  # scheduled tasks have no take_time edge


def test_repetitions_lower_estimator_std():
    td = problem_batch(random_specs([5], seed=6))
    td["repetitions"][0, 1, 3] = 2
    take = build_graph(obs_of(td), initial_distances(obs_of(td))).edge_attr["take_time"][0]
    scale = td["estimated_durations"][0].mean()
    np.testing.assert_allclose(float(take[3, 2 + 1, 1]), np.log1p(2), rtol=1e-6)
    np.testing.assert_allclose(float(take[3, 2 + 1, 2]), 15 * np.exp(-1.0) / scale, rtol=1e-5)


def test_features_do_not_depend_on_time_units():
    # Robots only, so the (absolute) estimator std is zero and every feature is unit-free.
    specs = random_specs([6], seed=7, humans=0)
    scaled = [
        ProblemSpec(
            s.durations * 7,
            s.deadline * 7,
            s.waits * np.array([1, 1, 7]),
            s.is_human,
            horizon=s.horizon * 7,
        )
        for s in specs
    ]
    g1, g2 = (
        build_graph(obs_of(t), initial_distances(obs_of(t)))
        for t in map(problem_batch, (specs, scaled))
    )
    for kind in g1.x:
        torch.testing.assert_close(g1.x[kind], g2.x[kind])
    for rel in g1.edge_attr:
        torch.testing.assert_close(g1.edge_attr[rel], g2.edge_attr[rel])


def test_padding_and_heterodata_export():
    pytest.importorskip("torch_geometric")  # the optional pyg extra
    specs = random_specs([4, 9], seed=8)
    gb = build_graph(obs_of(problem_batch(specs)), initial_distances(obs_of(problem_batch(specs))))
    alone = problem_batch(specs[:1])
    ga = build_graph(obs_of(alone), initial_distances(obs_of(alone)))
    da, db = to_heterodata(ga, 0), to_heterodata(gb, 0)
    assert da["task"].num_nodes == 6 and da["agent"].num_nodes == 4
    for kind in ("task", "agent", "state"):
        torch.testing.assert_close(da[kind].x, db[kind].x)
    for et in da.edge_types:
        torch.testing.assert_close(da[et].edge_index, db[et].edge_index)
        if "edge_attr" in da[et]:
            torch.testing.assert_close(da[et].edge_attr, db[et].edge_attr)
    # padded task nodes carry nothing
    assert (gb.x["task"][0, 6:] == 0).all() and not gb.mask["task"][0, 6:].any()
    assert not gb.adj["temporal"][0, 6:].any() and not gb.adj["temporal"][0, :, 6:].any()
