"""Step-based HetGAT scheduler: rebuilt graphs, valid schedules, log-probs, actor, checkpoints."""

from __future__ import annotations

import pytest
import torch
from tensordict.nn import TensorDictModule
from torchrl.objectives import ClipPPOLoss

from hybridnet_rl.checkpoints import load_policy, save_policy
from hybridnet_rl.policies import HetGATScheduler, get_policy
from hybridnet_rl.policies.graph import build_graph
from hybridnet_rl.policies.stn import finish_node, floyd_warshall, start_node, stn_weights
from hybridnet_rl.problem.io import load_data
from hybridnet_rl.problem.schedule import validate_action
from hybridnet_rl.problem.spec import problem_batch
from tests.conftest import policy_specs

SMALL_NET = dict(hidden_dim=16, num_heads=2, embed_dim=8, selector_hidden=8)


@pytest.fixture(scope="module")
def policy():
    torch.manual_seed(0)
    return HetGATScheduler(**SMALL_NET)


@pytest.mark.parametrize("scale", ["small", "medium", "large"])
def test_untrained_scheduler_gives_valid_schedules(policy, scale):
    if scale == "large":
        td = problem_batch(policy_specs([40, 37], seed=1))
    else:
        td = problem_batch(load_data(f"paper:{scale}", limit=2))
    with torch.no_grad():
        for decode in ("sample", "greedy", "best_of_k"):
            out = policy(td.clone(), decode=decode, num_samples=3)
            validate_action(td, out["action"])
            for b in range(td.batch_size[0]):
                pos = {int(t): k for k, (t, _) in enumerate(out["action"][b].tolist()) if t >= 0}
                assert all(pos[j] < pos[i] for i, j in torch.nonzero(td["wait_mask"][b]).tolist())
            assert torch.isfinite(out["sample_log_prob"]).all()


def test_graph_rebuilt_from_partial_schedule(policy):
    td = problem_batch(policy_specs([6, 4], seed=2))
    graphs = []
    handle = policy.encoder.register_forward_pre_hook(lambda mod, args: graphs.append(args[0]))
    try:
        out = policy(td.clone(), decode="sample")
    finally:
        handle.remove()
    obs = policy.observe(td)
    est, n, m = obs["estimated_durations"], 6, 4
    weights = stn_weights(obs)
    assigned = torch.full((2, n), -1)
    last = torch.full((2, m), -1)
    assert len(graphs) == n
    for step, graph in enumerate(graphs):
        expected = build_graph(obs, floyd_warshall(weights), assigned)
        for kind in expected.x:
            torch.testing.assert_close(graph.x[kind], expected.x[kind])
        for rel in expected.adj:
            assert torch.equal(graph.adj[rel], expected.adj[rel])
        consistent = (torch.diagonal(floyd_warshall(weights), dim1=1, dim2=2) >= 0).all(-1)
        for rel in expected.edge_attr:
            torch.testing.assert_close(
                graph.edge_attr[rel][consistent], expected.edge_attr[rel][consistent]
            )
        for b in range(2):  # apply this step's pick to the reference STN
            task, agent = out["action"][b, step].tolist()
            if task < 0:
                continue
            d = est[b, task, agent]
            s, f = start_node(task), finish_node(task, n)
            weights[b, s, f], weights[b, f, s] = d, -d
            if last[b, agent] >= 0:
                pf = finish_node(int(last[b, agent]), n)
                weights[b, s, pf] = min(float(weights[b, s, pf]), 0.0)
            last[b, agent], assigned[b, task] = task, agent


def test_teacher_forcing_and_variable_size_batching(policy):
    specs = policy_specs([5, 8, 3], seed=3)
    td = problem_batch(specs)
    obs = policy.observe(td)
    enc = policy.encode(obs)
    drawn = policy.decode(obs, enc, "sample")
    scored = policy.decode(obs, enc, "teacher", action=drawn.action)
    torch.testing.assert_close(scored.log_prob, drawn.log_prob, atol=1e-5, rtol=0)
    torch.testing.assert_close(scored.entropy, drawn.entropy, atol=1e-5, rtol=0)
    together = policy(td.clone(), decode="greedy")
    for b, spec in enumerate(specs):
        alone = policy(problem_batch([spec]), decode="greedy")
        assert together["action"][b, : spec.num_tasks].tolist() == alone["action"][0].tolist()
        torch.testing.assert_close(together["sample_log_prob"][b], alone["sample_log_prob"][0])


def test_actor_ppo_and_checkpoint(policy, tmp_path):
    td = problem_batch(policy_specs([5, 7], seed=4))
    td["durations"] = torch.full_like(td["durations"], float("nan"))  # never read
    actor = policy.make_actor()
    with torch.no_grad():
        data = actor(td.clone())
    validate_action(td, data["action"])
    rescored = actor.get_dist(data).log_prob(data["action"])
    torch.testing.assert_close(rescored, data["sample_log_prob"], atol=1e-5, rtol=0)
    critic = TensorDictModule(torch.nn.Linear(1, 1), in_keys=["value_in"], out_keys=["state_value"])
    data["value_in"] = torch.ones(2, 1)
    data["advantage"] = torch.tensor([[0.5], [-1.0]])
    data["value_target"] = torch.zeros(2, 1)
    losses = ClipPPOLoss(actor, critic)(data)
    (losses["loss_objective"] + losses["loss_critic"]).backward()
    assert all(torch.isfinite(p.grad).all() for p in policy.parameters() if p.grad is not None)

    path = save_policy(policy, tmp_path / "hetgat.pt")
    assert torch.load(path, weights_only=True)["policy"] == "hetgat"
    loaded = load_policy(path)
    assert isinstance(loaded, HetGATScheduler) and loaded.config == policy.config
    a, b = policy(td.clone(), decode="greedy"), loaded(td.clone(), decode="greedy")
    assert a["action"].tolist() == b["action"].tolist()
    assert isinstance(get_policy("hetgat", **SMALL_NET), HetGATScheduler)
