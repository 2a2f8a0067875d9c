"""The compiled step kernels give bit for bit what their torch fallback gives.

The partial schedule, the eligible tasks and the deadline-aware mask are driven through random
placements (padded tasks and agents, deadlines, waits, cyclic waits, inactive rows) with the
kernels and without, and compared after every step; then whole decodes of shipped checkpoints
(every feature combination) and EDF.
"""

from __future__ import annotations

import pytest
import torch

from hybridnet_rl import step_kernels
from hybridnet_rl.checkpoints import load_policy, resolve_checkpoint
from hybridnet_rl.policies.decoding import DeadlineMask, deadline_limit, decode_state
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.solvers import get_solver
from tests.test_decode_reference import reference_batch

pytestmark = pytest.mark.skipif(step_kernels.numba is None, reason="numba is not installed")


def problems(name: str):
    if name == "cyclic":
        return reference_batch("hybridnet")
    return get_generator(name, seed=3, **({"num_tasks": (8, 30)} if name == "large" else {}))(4)


def _snapshot(state, mask, done) -> dict[str, torch.Tensor]:
    task_ok, agent_ok = mask.pairs(state.eligible(done))
    return {
        "assigned": state.assigned.clone(),
        "open": state.open.clone(),
        "pending": state.pending.clone(),
        "last_task": state.last_task.clone(),
        "agent_free": state.agent_free.clone(),
        "release": state.release().clone(),
        "start": state.start,
        "finish": state.finish,
        "eligible": state.eligible(done),
        "task_ok": task_ok,
        "agent_ok": agent_ok,
    }


def _run(td, compiled: bool, seed: int) -> list[dict[str, torch.Tensor]]:
    """Random valid placements (a random eligible pair per row; some rows skip steps)."""
    gen = torch.Generator().manual_seed(seed)
    context = step_kernels.torch_only() if not compiled else torch.enable_grad()
    with context:
        obs = {key: td[key] for key in td.keys()}
        state = decode_state(obs, timed=True)
        assert state._kernel == compiled
        mask = DeadlineMask(state, deadline_limit(obs))
        out = []
        for step in range(state.task_mask.shape[1]):
            done = (step >= state.num_tasks).unsqueeze(-1)
            out.append(_snapshot(state, mask, done))
            task_ok, _ = mask.pairs(state.eligible(done))
            flat = task_ok.flatten(1).float() + 1e-3 * state.agent_mask.repeat_interleave(
                task_ok.shape[2], 1
            )
            pick = torch.multinomial(flat, 1, generator=gen).squeeze(-1)
            agent, task = pick // task_ok.shape[2], pick % task_ok.shape[2]
            active = state.active & (torch.rand(task.shape, generator=gen) < 0.9)
            state.place(task, agent, active)
        out.append(_snapshot(state, mask, (state.step >= state.num_tasks).unsqueeze(-1)))
    return out


@pytest.mark.parametrize("name", ["large", "mix", "cyclic"])
def test_partial_schedule_and_mask_match_the_torch_code(name):
    td = problems(name)
    compiled, plain = _run(td, True, 0), _run(td, False, 0)
    for step, (a, b) in enumerate(zip(compiled, plain, strict=True)):
        for key in a:
            assert a[key].dtype == b[key].dtype, key
            assert torch.equal(a[key].nan_to_num(-7.0), b[key].nan_to_num(-7.0)), (step, key)


@pytest.mark.parametrize(
    "checkpoint", ["hybridnet", "hybridnet-dynamic", "hybridnet-medium", "hetgat-small-batch-mean"]
)
@pytest.mark.parametrize("mode", ["sample", "greedy", "teacher"])
def test_decodes_match_the_torch_code(checkpoint, mode):
    policy = load_policy(resolve_checkpoint(checkpoint))
    td = problems("mix")
    obs = policy.observe(td)

    def decode(action=None):
        # teacher forcing records the graph (the torch selectors), the others do not (the
        # fused ones)
        gen = torch.Generator().manual_seed(1)
        with torch.set_grad_enabled(mode == "teacher"):
            return policy.decode(obs, policy.encode(obs), mode, action=action, generator=gen)

    action = None
    if mode == "teacher":
        with torch.no_grad():
            action = policy.decode(obs, policy.encode(obs), "sample").action
    with step_kernels.torch_only():
        plain = decode(action)
    compiled = decode(action)
    for field in ("action", "log_prob_agent", "log_prob_task", "entropy"):
        assert torch.equal(getattr(compiled, field), getattr(plain, field)), field


@pytest.mark.parametrize("name", ["large", "cyclic"])
def test_edf_matches_the_torch_code(name):
    td = problems(name)
    solver = get_solver("edf")
    with step_kernels.torch_only():
        plain = solver.solve(td.clone())
    compiled = solver.solve(td.clone())
    assert torch.equal(compiled["action"], plain["action"])
