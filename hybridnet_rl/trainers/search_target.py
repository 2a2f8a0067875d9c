"""Search-improved targets of ``trainer.objective=self_imitation`` (``trainer.search``).

Self-imitation fits the best of a problem's ``K`` sampled schedules. With ``trainer.search``
that schedule first goes through a few iterations of the batched local search
(:class:`~hybridnet_rl.solvers.local_search.LocalSearch`), so the policy imitates a schedule
better than any it sampled: expert iteration, with the search as the expert. It scores on the
estimated durations (what the policy observes). It searches under the exact semantics, whose
evaluator is 10-60x faster than the reference rule's at 40-100 tasks
(``benchmarks/results/evaluator_speed.md``), and under another run semantics keeps a found
schedule only where that semantics scores it better than the sample; so a target is never worse
than the sample under the run's own rule. It runs a fixed number of iterations, not a time
budget, and its moves are seeded from the step's seed, so a resumed run repeats an
uninterrupted one.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import torch
from tensordict import TensorDictBase

from hybridnet_rl.envs import RunSettings
from hybridnet_rl.solvers.local_search import LocalSearch

#: The required keys of ``trainer.search``.
SEARCH_KEYS: tuple[str, ...] = ("iterations", "neighbours")
#: Its optional key: the most nats by which a target may be less likely than the sample
#: under the policy (``None``: no bound), read by the self-imitation loss.
NLL_GAP_KEY = "max_nll_gap"


def search_options_error(value) -> str | None:
    """Why ``trainer.search`` is neither ``None`` nor ``{iterations: int >= 1, neighbours: int
    >= 1}`` with an optional ``max_nll_gap: number >= 0 | null``."""
    if value is None:
        return None
    if not isinstance(value, Mapping) or not (
        set(SEARCH_KEYS) <= set(value) <= {*SEARCH_KEYS, NLL_GAP_KEY}
    ):
        return (
            f"must be null or a mapping with the keys {list(SEARCH_KEYS)} "
            f"and optionally {NLL_GAP_KEY!r}"
        )
    for key in SEARCH_KEYS:
        v = value[key]
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            return f"{key} must be an integer >= 1, got {v!r}"
    gap = value.get(NLL_GAP_KEY)
    if gap is not None and (isinstance(gap, bool) or not isinstance(gap, int | float) or gap < 0):
        return f"{NLL_GAP_KEY} must be a number >= 0 or null, got {gap!r}"
    return None


class SearchTarget:
    """Improves self-imitation targets with ``iterations`` of local search.

    Args:
        settings: the run's settings (its semantics and list-order start rule score moves).
        iterations: local-search iterations per step (all problems of the step at once).
        neighbours: moves drawn per problem and iteration.
        seed_of_step: the current step's seed (the collector's), which seeds the moves.
    """

    def __init__(
        self,
        settings: RunSettings,
        iterations: int,
        neighbours: int,
        seed_of_step: Callable[[], int],
    ) -> None:
        error = search_options_error({"iterations": iterations, "neighbours": neighbours})
        if error is not None:
            raise ValueError(f"search: {error}")
        self.search = LocalSearch(
            semantics="exact",
            neighbours=neighbours,
            max_iterations=iterations,
            patience=iterations,
            restrict_same_time=settings.restrict_same_time,
        )
        self.judge = None
        if settings.semantics != "exact":
            self.judge = LocalSearch(
                semantics=settings.semantics, restrict_same_time=settings.restrict_same_time
            )
        self.seed_of_step = seed_of_step

    def __call__(
        self, td: TensorDictBase, action: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(improved [B, N, 2], changed [B])`` for schedules ``action`` of ``td``'s problems."""
        generator = torch.Generator(device=action.device).manual_seed(self.seed_of_step())
        action = action.long()
        found = self.search(td, action, generator=generator).action
        if self.judge is not None:
            plan = self.judge.plan(td)
            (old, old_second), (new, new_second) = (
                self.judge.score(plan, a) for a in (action, found)
            )
            better = (new < old) | ((new == old) & (new_second < old_second))
            found = torch.where(better.view(-1, 1, 1), found, action)
        changed = (found != action).flatten(1).any(-1)
        return found, changed
