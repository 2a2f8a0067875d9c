"""HybridNet: valid schedules, masks, log-prob consistency, batching, actor/PPO, checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict.nn import TensorDictModule, set_interaction_type
from torchrl.objectives import ClipPPOLoss

from hybridnet_rl.checkpoints import CheckpointError, load_policy, save_policy, write_checkpoint
from hybridnet_rl.policies import HybridNetPolicy, get_policy
from hybridnet_rl.problem.io import load_data
from hybridnet_rl.problem.schedule import evaluate_schedule, validate_action
from hybridnet_rl.problem.spec import ProblemSpec, problem_batch
from tests.conftest import policy_specs

SMALL_NET = dict(hidden_dim=16, num_heads=2, lstm_dim=8, selector_hidden=16)


def scale_batch(scale):
    if scale == "large":
        return problem_batch(policy_specs([40, 36], seed=4))
    return problem_batch(load_data(f"paper:{scale}", limit=3))


def assert_waits_respected(td, action):
    for b in range(action.shape[0]):
        pos = {int(t): k for k, (t, _) in enumerate(action[b].tolist()) if t >= 0}
        for i, j in torch.nonzero(td["wait_mask"][b]).tolist():
            assert pos[j] < pos[i], f"task {i} listed before its wait predecessor {j}"


@pytest.fixture(scope="module")
def policy():
    torch.manual_seed(0)
    return HybridNetPolicy(**SMALL_NET)


@pytest.mark.parametrize("scale", ["small", "medium", "large"])
@pytest.mark.parametrize("decode", ["sample", "greedy", "best_of_k"])
def test_untrained_policy_gives_valid_schedules(policy, scale, decode):
    td = scale_batch(scale)
    with torch.no_grad():
        out = policy(td.clone(), decode=decode, num_samples=4)
    validate_action(td, out["action"])
    assert_waits_respected(td, out["action"])
    assert torch.isfinite(out["sample_log_prob"]).all() and (out["sample_log_prob"] <= 0).all()
    assert (out["entropy"] >= 0).all()
    torch.testing.assert_close(out["sample_log_prob"], out["log_prob_agent"] + out["log_prob_task"])


def test_default_paper_config_runs():
    td = scale_batch("small")
    out = get_policy("hybridnet")(td.clone(), decode="greedy")
    validate_action(td, out["action"])


def test_padded_agents_never_chosen(policy):
    specs = policy_specs([6], seed=1, agents=4) + policy_specs([9], seed=2, agents=3)
    td = problem_batch(specs)
    assert not td["agent_mask"][1, 3]
    rows = policy.rollout(td, "sample", num_samples=32)
    agents = rows.action.view(2, 32, -1, 2)[1, :, :9, 1]
    assert (agents >= 0).all() and (agents < 3).all()


def test_forced_decisions_have_zero_log_prob(policy):
    # one agent and a wait chain 0 <- 1 <- 2: every decision is forced
    spec = ProblemSpec(np.array([[10.0], [20.0], [30.0]]), waits=np.array([[1, 0, 1], [2, 1, 1]]))
    out = policy(problem_batch([spec]), decode="sample")
    assert out["action"][0].tolist() == [[0, 0], [1, 0], [2, 0]]
    assert out["sample_log_prob"].abs().max() < 1e-6 and out["entropy"].abs().max() < 1e-6


def test_cyclic_waits_still_give_a_schedule(policy):
    spec = ProblemSpec(np.full((3, 2), 10.0), waits=np.array([[0, 1, 1], [1, 0, 1]]))
    td = problem_batch([spec])
    out = policy(td.clone(), decode="greedy")
    validate_action(td, out["action"])
    assert not evaluate_schedule(td, out["action"])["feasible"].any()


def test_deadline_mask_avoids_predictable_misses():
    # task 0 must run first on agent 0 to meet its deadline of 10
    spec = ProblemSpec(
        np.array([[5.0, 50.0], [20.0, 20.0], [20.0, 20.0]]), np.array([10, np.inf, np.inf])
    )
    td = problem_batch([spec])
    torch.manual_seed(1)
    feasible = {}
    for masked in (False, True):
        pol = HybridNetPolicy(**SMALL_NET, deadline_mask=masked)
        rows = pol.rollout(td, "sample", num_samples=64)
        tdk = td[torch.zeros(64, dtype=torch.long)]
        feasible[masked] = evaluate_schedule(tdk, rows.action)["feasible"]
    assert feasible[True].all()
    assert not feasible[False].all()


@pytest.mark.parametrize("mode", ["sample", "greedy"])
def test_teacher_forcing_reproduces_log_prob(policy, mode):
    td = problem_batch(policy_specs([7, 12, 4], seed=3))
    obs = policy.observe(td)
    enc = policy.encode(obs)
    drawn = policy.decode(obs, enc, mode)
    scored = policy.decode(obs, enc, "teacher", action=drawn.action)
    for name in ("log_prob_agent", "log_prob_task", "entropy"):
        torch.testing.assert_close(getattr(scored, name), getattr(drawn, name), atol=1e-5, rtol=0)
    with pytest.raises(ValueError, match="not a schedule"):
        policy.decode(obs, enc, "teacher", action=torch.full_like(drawn.action, -1))


def test_variable_size_batch_matches_problems_alone(policy):
    specs = policy_specs([5, 12, 8], seed=5)
    together = policy(problem_batch(specs), decode="greedy")
    for b, spec in enumerate(specs):
        alone = policy(problem_batch([spec]), decode="greedy")
        n = spec.num_tasks
        assert together["action"][b, :n].tolist() == alone["action"][0].tolist()
        assert (together["action"][b, n:] == -1).all()
        torch.testing.assert_close(together["sample_log_prob"][b], alone["sample_log_prob"][0])


def test_agent_lstm_state_carries_over(policy, monkeypatch):
    td = problem_batch(policy_specs([10], seed=6, agents=2))
    calls = []
    cell = torch.lstm_cell

    def recording(x, hx, w_ih, *weights):
        out = cell(x, hx, w_ih, *weights)
        if w_ih is policy.agent_lstm.weight_ih:  # the module's own cell, with its weights
            assert all(
                torch.equal(a, b) for a, b in zip(out, policy.agent_lstm(x, hx), strict=True)
            )
            calls.append((hx[0].clone(), hx[1].clone(), out[0].clone(), out[1].clone()))
        return out

    monkeypatch.setattr(torch, "lstm_cell", recording)
    out = policy(td.clone(), decode="greedy")
    agents = out["action"][0, :, 1].tolist()
    assert len(calls) == len(agents)
    last = {}
    for step, a in enumerate(agents):
        h_in, c_in, h_out, c_out = (t[0] for t in calls[step])
        if a in last:  # input state = this agent's previous output, not the encoder's
            torch.testing.assert_close(h_in, last[a][0])
            torch.testing.assert_close(c_in, last[a][1])
        last[a] = (h_out, c_out)
    assert len(set(agents)) < len(agents)  # some agent was picked twice


def test_best_of_k_keeps_best_estimated_sample_without_true_durations(policy):
    td = problem_batch(load_data("paper:small", limit=4))
    td["estimated_durations"] = td["durations"] + 3.0
    td["durations"] = torch.full_like(td["durations"], float("nan"))  # must never be read
    k = 8
    gen = torch.Generator().manual_seed(7)
    out = policy(td.clone(), decode="best_of_k", num_samples=k, generator=gen)
    rows = policy.rollout(td, "sample", k, generator=torch.Generator().manual_seed(7))
    tdk = td[torch.arange(4).repeat_interleave(k)]
    res = evaluate_schedule(tdk, rows.action, durations=tdk["estimated_durations"])
    for b in range(4):
        cand = slice(b * k, (b + 1) * k)
        feas, mk = res["feasible"][cand], res["makespan"][cand]
        key = [
            (not f, -int(e), float(m))
            for f, e, m in zip(feas, res["num_executed"][cand], mk, strict=True)
        ]
        best = min(range(k), key=key.__getitem__)
        assert out["action"][b].tolist() == rows.action[b * k + best].tolist()
        torch.testing.assert_close(out["sample_log_prob"][b], rows.log_prob[b * k + best])


def test_probabilistic_actor_and_clip_ppo_loss(policy):
    td = problem_batch(policy_specs([6, 9], seed=8))
    actor = policy.make_actor()
    assert {id(p) for p in actor.parameters()} == {id(p) for p in policy.parameters()}
    with torch.no_grad():
        data = actor(td.clone())
    validate_action(td, data["action"])
    rescored = actor.get_dist(data).log_prob(data["action"])
    torch.testing.assert_close(rescored, data["sample_log_prob"], atol=1e-5, rtol=0)
    with set_interaction_type("deterministic"), torch.no_grad():
        greedy = actor(td.clone())
    assert greedy["action"].tolist() == policy(td.clone(), decode="greedy")["action"].tolist()

    critic = TensorDictModule(torch.nn.Linear(1, 1), in_keys=["value_in"], out_keys=["state_value"])
    data["value_in"] = data["horizon"].unsqueeze(-1) / 1000
    data["advantage"] = torch.tensor([[1.0], [-0.5]])
    data["value_target"] = torch.zeros(2, 1)
    loss = ClipPPOLoss(actor, critic, entropy_coeff=0.01)
    losses = loss(data)
    total = losses["loss_objective"] + losses["loss_critic"] + losses["loss_entropy"]
    assert torch.isfinite(total)
    total.backward()
    grads = [p.grad for p in policy.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert any(g.abs().sum() > 0 for g in grads)


def test_registry_and_checkpoint_round_trip(policy, tmp_path):
    assert isinstance(get_policy("hybridnet", **SMALL_NET), HybridNetPolicy)
    with pytest.raises(KeyError, match="unknown policy"):
        get_policy("nope")
    path = save_policy(policy, tmp_path / "hn.pt")
    raw = torch.load(path, weights_only=True)
    assert raw["policy"] == "hybridnet" and raw["config"]["num_heads"] == 2
    loaded = load_policy(path, policy="hybridnet")
    td = problem_batch(policy_specs([7], seed=9))
    a, b = policy(td.clone(), decode="greedy"), loaded(td.clone(), decode="greedy")
    assert a["action"].tolist() == b["action"].tolist()
    torch.testing.assert_close(a["sample_log_prob"], b["sample_log_prob"])
    with pytest.raises(CheckpointError, match="holds a 'hybridnet' policy, not 'hetgat'"):
        load_policy(path, policy="hetgat")
    raw["config"]["num_heads"] = 4
    write_checkpoint(raw, tmp_path / "bad.pt")
    with pytest.raises(CheckpointError, match="weights do not match"):
        load_policy(tmp_path / "bad.pt")
    write_checkpoint({"state_dict": {}}, tmp_path / "worse.pt")
    with pytest.raises(CheckpointError, match="needs the keys"):
        load_policy(tmp_path / "worse.pt")


def test_chunked_decoding_matches_one_pass():
    torch.manual_seed(2)
    pol = HybridNetPolicy(**SMALL_NET)
    td = problem_batch(policy_specs([5, 9, 7, 6], seed=10))
    obs = pol.observe(td)
    enc = pol.encode(obs)
    whole = pol.decode(obs, enc, "greedy")
    pol.max_rows = 3
    chunked = pol.decode(obs, enc, "greedy")
    scored = pol.decode(obs, enc, "teacher", action=whole.action)
    assert torch.equal(whole.action, chunked.action)
    torch.testing.assert_close(chunked.log_prob, whole.log_prob)
    torch.testing.assert_close(scored.log_prob, whole.log_prob)


@pytest.mark.parametrize(
    ("name", "size", "selector_default"),
    [("hybridnet", "lstm_dim", 64), ("hetgat", "embed_dim", 32)],
)
def test_config_records_every_constructor_argument(name, size, selector_default):
    """The checkpoint config is the constructor's arguments, defaults of every level included."""
    policy = get_policy(name, num_heads=2, **{size: 8})
    own = {size: 8, "selector_hidden": selector_default}
    common = dict(hidden_dim=64, num_heads=2, num_layers=3, deadline_mask=False)
    common["scale_invariant"] = common["dynamic_features"] = False
    common["assignment_features"] = False
    assert policy.config == {**own, **common, "num_samples": 16}
    assert get_policy(name, **policy.config).config == policy.config
    with pytest.raises(TypeError, match="hiden_dim"):
        get_policy(name, hiden_dim=3)
