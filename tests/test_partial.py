"""PartialSchedule: ready tasks, planned times, list layout and the cyclic-wait fallback."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hybridnet_rl.problem.partial import PartialSchedule
from hybridnet_rl.problem.schedule import evaluate_schedule
from hybridnet_rl.problem.spec import ProblemSpec, problem_batch
from tests.conftest import policy_specs


def state_of(td, timed: bool = True) -> PartialSchedule:
    durations = td["durations"] if timed else None
    return PartialSchedule(
        td["task_mask"], td["agent_mask"], td["wait"], td["wait_mask"], durations
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_ready_order_matches_the_evaluator(seed):
    """Placing ready tasks in random order on random agents plans the evaluator's exact times."""
    td = problem_batch(policy_specs([4, 7, 5], seed=seed, agents=3))  # acyclic waits
    state = state_of(td)
    gen = torch.Generator().manual_seed(seed)
    for _ in range(td["task_mask"].shape[1]):
        ready = state.ready()
        task = torch.rand(ready.shape, generator=gen).masked_fill(~ready, -1.0).argmax(-1)
        agent = torch.randint(0, 3, task.shape, generator=gen)
        state.place(task, agent, state.active)
    assert state.scheduled.sum(-1).tolist() == [4, 7, 5]
    assert (state.action[1:, 7:] == -1).all() and (state.action[0, 4:] == -1).all()
    # without deadlines and horizon the evaluator times every pair (it stops at a miss)
    relaxed = td.clone()
    relaxed["deadline"].fill_(float("inf"))
    relaxed["horizon"].fill_(1e9)
    res = evaluate_schedule(relaxed, state.action)
    assert res["feasible"].all()
    real = td["task_mask"]
    torch.testing.assert_close(state.start[real], res["start_time"][real])
    torch.testing.assert_close(state.finish[real], res["finish_time"][real])


def test_waits_gate_readiness_and_release():
    # task 2 waits on task 0 (w = 4) and task 1 (w = 1)
    spec = ProblemSpec(
        np.array([[3.0, 5.0], [2.0, 2.0], [1.0, 4.0]]), waits=np.array([[2, 0, 4], [2, 1, 1]])
    )
    td = problem_batch([spec])
    state = state_of(td)
    assert state.ready().tolist() == [[True, True, False]]
    one = torch.zeros(1, dtype=torch.long)
    state.place(one * 0, one * 0, state.active)  # task 0 on agent 0: [0, 3]
    assert state.ready().tolist() == [[False, True, False]]
    state.place(one + 1, one + 1, state.active)  # task 1 on agent 1: [0, 2]
    assert state.ready().tolist() == [[False, False, True]]
    assert state.release(one + 2).tolist() == [7.0]
    assert state.earliest_finish(one + 2).tolist() == [[8.0, 11.0]]
    state.place(one + 2, one, state.active)
    assert state.action[0].tolist() == [[0, 0], [1, 1], [2, 0]]
    assert state.last_task.tolist() == [[2, 1]] and state.agent_free.tolist() == [[8.0, 2.0]]
    assert not state.active.any()


def test_cyclic_waits_make_every_open_task_ready():
    spec = ProblemSpec(np.ones((3, 2)), waits=np.array([[0, 1, 1], [1, 0, 1]]))
    state = state_of(problem_batch([spec]), timed=False)
    assert state.ready().tolist() == [[False, False, True]]
    two = torch.full((1,), 2)
    state.place(two, two * 0, state.active)
    assert state.ready().tolist() == [[True, True, False]]  # only the cycle is left


def test_inactive_rows_are_left_alone():
    td = problem_batch([ProblemSpec(np.ones((2, 2))), ProblemSpec(np.ones((1, 2)))])
    state = state_of(td)
    zero = torch.zeros(2, dtype=torch.long)
    state.place(zero, zero, state.active)
    assert state.active.tolist() == [True, False]
    state.place(zero + 1, zero, torch.tensor([True, False]))
    assert state.action.tolist() == [[[0, 0], [1, 0]], [[0, 0], [-1, -1]]]
    assert state.assigned.tolist() == [[0, 0], [0, -1]]
    assert state.finish[1].isnan().tolist() == [False, True]
