"""Decoding machinery: the noise and picks of ``multinomial``, the summed records, the deadline mask
against its first (slower) formulation, and sampling that refuses nan."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hybridnet_rl.policies import HybridNetPolicy
from hybridnet_rl.policies.decoding import (
    DeadlineMask,
    PickLog,
    StepNoise,
    choose,
    deadline_limit,
    decode_state,
)
from hybridnet_rl.problem.spec import ProblemSpec, problem_batch
from tests.conftest import policy_specs


@pytest.mark.parametrize("per_pick", [False, True])
def test_block_noise_gives_multinomials_picks(per_pick):
    """Noise drawn for blocks of steps (or per pick, as off the CPU) picks what one multinomial
    call per pick would."""
    rows, widths, steps = 5, (3, 7), 11
    gen = torch.Generator().manual_seed(0)
    logits = [torch.randn(steps, rows, w, generator=gen) for w in widths]
    logits[1][:, :, 2] = float("-inf")  # masked choices are never drawn
    like = torch.zeros(1)
    noise = StepNoise(rows, widths, steps, like, torch.Generator().manual_seed(1))
    noise.block, noise.per_pick = 4, per_pick  # blocks of 4, 4 and 3 steps
    reference = torch.Generator().manual_seed(1)
    for step in range(steps):
        for logit, q in zip(logits, noise.next(), strict=True):
            logp = torch.log_softmax(logit[step], -1)
            want = torch.multinomial(logp.exp(), 1, generator=reference).squeeze(-1)
            assert torch.equal(choose(logp, "sample", q, None)[0], want)
    assert torch.equal(noise.generator.get_state(), reference.get_state())


@pytest.mark.parametrize("block", [1, 4])
def test_pick_log_sums_like_one_sum_per_step(block):
    gen = torch.Generator().manual_seed(2)
    rows, steps = 6, 9
    agent_mask = torch.rand(rows, 3, generator=gen) < 0.8
    agent_mask[:, 0] = True
    log = PickLog(torch.zeros(rows), agent_mask, block=block)
    lp_a = lp_t = ent = torch.zeros(rows)
    for step in range(steps):
        active = torch.arange(rows) + 3 > step
        task_ok = torch.rand(rows, 5, generator=gen) < 0.6
        task_ok[:, step % 5] = True
        la = torch.log_softmax(
            torch.randn(rows, 3, generator=gen).masked_fill(~agent_mask, -1e30), -1
        )
        la = la.masked_fill(~agent_mask, float("-inf"))
        lt = torch.log_softmax(torch.randn(rows, 5, generator=gen).masked_fill(~task_ok, -1e30), -1)
        lt = lt.masked_fill(~task_ok, float("-inf"))
        a, t = la.argmax(-1), lt.argmax(-1)
        log.add(active, (la, None, None, a), (lt, lt.exp(), task_ok, t))
        ea = -(la.exp() * la.masked_fill(~agent_mask, 0.0)).sum(-1)
        et = -(lt.exp() * lt.masked_fill(~task_ok, 0.0)).sum(-1)
        lp_a = lp_a + torch.where(active, la.gather(1, a[:, None]).squeeze(-1), 0.0)
        lp_t = lp_t + torch.where(active, lt.gather(1, t[:, None]).squeeze(-1), 0.0)
        ent = ent + torch.where(active, ea + et, 0.0)
    for got, want in zip(log.result(), (lp_a, lp_t, ent), strict=True):
        assert torch.equal(got, want)


def _first_deadline_mask(state, eligible, limit):
    """The deadline-aware mask as first written (``[R, N, M]``), for comparison."""

    def min_of_others(x, dim):
        if x.shape[dim] == 1:
            return torch.full_like(x, float("inf"))
        low, idx = x.topk(2, dim=dim, largest=False)
        first, second = low.narrow(dim, 0, 1), low.narrow(dim, 1, 1)
        shape = [1] * x.dim()
        shape[dim] = x.shape[dim]
        position = torch.arange(x.shape[dim]).view(shape)
        return torch.where(position == idx.narrow(dim, 0, 1), second, first)

    amask = state.agent_mask.unsqueeze(1)
    finish = state.earliest_finish()
    limit = limit.unsqueeze(-1)
    open_ = (state.task_mask & ~state.scheduled).unsqueeze(-1)
    reachable = open_ & (finish.amin(-1, keepdim=True) <= limit)
    needs = reachable & (min_of_others(finish, -1) > limit)
    latest_end = torch.where(needs, limit - state.durations, float("inf"))
    others_ok = finish <= min_of_others(latest_end, 1)
    ok = (finish <= limit) & others_ok & eligible.unsqueeze(-1) & amask
    plain = eligible.unsqueeze(-1) & amask
    return torch.where(ok.flatten(1).any(-1).view(-1, 1, 1), ok, plain)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_deadline_mask_equals_its_first_formulation(seed):
    """Tight deadlines (some tasks fit one agent only), padded agents, one agent alone, and
    ties of integer times; every step of random placements."""
    rng = np.random.default_rng(seed)
    specs = policy_specs([9, 12], seed=seed, agents=3) + policy_specs([7], seed=seed, agents=2)
    specs.append(ProblemSpec(rng.integers(5, 20, size=(6, 1)).astype(float), np.full(6, 40.0)))
    for spec in specs:  # about half the tasks due soon
        spec.deadline[rng.random(spec.num_tasks) < 0.5] = float(rng.integers(20, 60))
    td = problem_batch(specs)
    obs = {k: td[k] for k in ("task_mask", "agent_mask", "wait", "wait_mask", "deadline")}
    obs["estimated_durations"], obs["horizon"] = td["estimated_durations"], td["horizon"]
    state = decode_state(obs, timed=True)
    limit = deadline_limit(obs)
    mask = DeadlineMask(state, limit)
    gen = torch.Generator().manual_seed(seed)
    n, rows = td["task_mask"].shape[1], td.batch_size[0]
    done_at = torch.arange(n)[:, None, None] >= state.num_tasks[:, None]
    passed = 0
    for step in range(n):
        eligible = state.eligible(done_at[step])
        want = _first_deadline_mask(state, eligible, limit)
        got = mask(eligible)
        assert torch.equal(got.transpose(1, 2), want), f"step {step}"
        passed += int((got != (eligible.unsqueeze(1) & state.agent_mask.unsqueeze(-1))).sum())
        task = torch.rand(rows, n, generator=gen).masked_fill(~eligible, -1.0).argmax(-1)
        agents = state.agent_mask.shape[1]
        real = torch.rand(rows, agents, generator=gen).masked_fill(~state.agent_mask, -1.0)
        state.place(task, real.argmax(-1), state.active)
    assert passed > 0  # the mask did close pairs


def test_sampling_refuses_nan_probabilities():
    torch.manual_seed(0)
    policy = HybridNetPolicy(hidden_dim=8, num_heads=2, lstm_dim=4, selector_hidden=8)
    with torch.no_grad():
        policy.agent_selector.head[-1].bias.fill_(float("nan"))
    with pytest.raises(RuntimeError, match="nan or inf"):
        policy(problem_batch(policy_specs([5], seed=1)), decode="sample")


def test_a_registered_ranked_strategy_is_ranked_everywhere(monkeypatch):
    """A new ranked entry of DECODE_STRATEGIES takes scenarios and is validated with K samples,
    as best_of_k is: both read the strategy, not the name ``best_of_k``."""
    from hybridnet_rl.envs import RunSettings
    from hybridnet_rl.policies.decoding import DECODE_STRATEGIES, DecodeStrategy, check_scenarios
    from hybridnet_rl.trainers.validation import Validator

    monkeypatch.setitem(DECODE_STRATEGIES, "ranked_twin", DecodeStrategy("sample", ranked=True))
    check_scenarios(4, 1.0, "ranked_twin")
    with pytest.raises(ValueError, match="scenarios rank"):
        check_scenarios(4, 1.0, "sample")
    torch.manual_seed(0)
    policy = HybridNetPolicy(hidden_dim=8, num_heads=2, lstm_dim=4, selector_hidden=8)
    problems = problem_batch(policy_specs([5, 6, 7], seed=2))
    decodes = ["best_of_k", "ranked_twin", "sample"]
    out = Validator(problems, RunSettings(rounds=1), decodes, samples=8, optimum=False)(policy)
    for key in ("feasibility_pct", "adjusted_makespan"):
        assert out[f"ranked_twin/{key}"] == out[f"best_of_k/{key}"]
    assert out["ranked_twin/adjusted_makespan"] < out["sample/adjusted_makespan"]
