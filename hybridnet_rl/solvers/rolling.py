"""``cpsat-rolling``: the learning-aware CP-SAT model on a rolling horizon.

Every round it plans the next ``horizon`` rounds (fewer near the end of the run) jointly with
:func:`~hybridnet_rl.solvers.cpsat_rounds.solve_rounds` on what it observes now (the estimator's
durations and the learning curves, :func:`~hybridnet_rl.solvers.cpsat_rounds.planning_tables`),
executes the plan's first round, and plans again next round from the repetitions and estimates
the environment then reports. It is meant for stochastic humans and a noisy estimator, where a
plan made at round 1 goes stale; with deterministic, exactly estimated humans and ``horizon``
the run's rounds its first plan is the ``cpsat-rounds`` one.
"""

from __future__ import annotations

from tensordict import TensorDict

from hybridnet_rl.solvers._common import planning_inputs
from hybridnet_rl.solvers.base import register_solver
from hybridnet_rl.solvers.cpsat_rounds import _RoundsPlanner


@register_solver("cpsat-rolling")
class CPSATRollingSolver(_RoundsPlanner):
    """Plan ``horizon`` rounds, execute the first, observe, plan again (see the module docstring).

    Writes the keys of :class:`~hybridnet_rl.solvers.cpsat_rounds.CPSATRoundsSolver` for the
    round it executes; ``plan_objective`` and ``plan_bound`` are those of that round's plan.
    Its fallback is theirs, per round: where a round's joint search fails, that round plays the
    myopic CP-SAT schedule (or EDF's where that has none).

    Args:
        time_limit: seconds per problem for each round's joint model.
        num_workers: CP-SAT search workers.
        horizon: rounds planned jointly (default: the run's, ``settings.rounds``).
        hint_share: share of ``time_limit`` spent on the myopic hint.
        settings, duration_key: see :class:`~hybridnet_rl.solvers.base.Solver`.
    """

    def solve(self, td: TensorDict) -> TensorDict:
        dur = planning_inputs(td, self.duration_key)
        _, length = self._round_and_length(td)
        actions, plans = self._plan(td, dur, length)
        return self._keys(td, dur, actions[0], plans, 0, [p.wall_time for p in plans])
