"""The step-based HetGAT scheduler (the paper's HetGAT baseline, docs/reference-semantics.md §5.5).

After every (task, agent) pick the graph is rebuilt from the partial schedule (the STN gains the
pick's exact estimated duration and its agent-sequence edge, the task becomes scheduled, its
``take_time`` edges give way to an ``assigned_to`` edge) and re-encoded; there is no LSTM. The
STN distances are updated incrementally (:func:`~hybridnet_rl.policies.stn.schedule_pair`,
``O(V^2)`` per pick) rather than re-solved. Selectors follow the reference ``ClassifierDeep``:
two hidden layers of 32.
"""

from __future__ import annotations

import torch
from torch import Tensor

from hybridnet_rl.policies.base import SchedulingPolicy, register_policy
from hybridnet_rl.policies.graph import NUM_EVENTS, build_graph, initial_distances
from hybridnet_rl.policies.hybridnet import Selector
from hybridnet_rl.policies.stn import distance_floor, schedule_pair, stn_weights
from hybridnet_rl.problem.partial import PartialSchedule


@register_policy("hetgat")
class HetGATScheduler(SchedulingPolicy):
    """Step-based HetGAT scheduling policy.

    Args:
        embed_dim: encoder output size per node (reference: 32).
        selector_hidden: width of the selectors' two hidden layers (reference: 32).
        **common: the encoder sizes and decoding options of :class:`SchedulingPolicy`.
    """

    enc_keys = ("stn_distance",)

    def __init__(self, embed_dim: int = 32, selector_hidden: int = 32, **common) -> None:
        super().__init__(**common)
        for option in ("dynamic_features", "assignment_features", "learning_features"):
            if getattr(self, option):
                raise ValueError(
                    f"{option} is a HybridNet option: the HetGAT scheduler re-encodes the "
                    "partial schedule at every step already"
                )
        self.encoder = self.make_encoder(embed_dim)
        self.agent_selector = Selector((embed_dim, embed_dim), selector_hidden, depth=2)
        self.task_selector = Selector((embed_dim,) * 3, selector_hidden, depth=2)

    def encode(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {"stn_distance": initial_distances(obs)}

    def start_decoding(self, obs: dict, enc: dict, state: PartialSchedule) -> dict:
        lower = distance_floor(stn_weights(obs))
        return {"obs": obs, "dist": enc["stn_distance"], "lower": lower}

    def agent_logits(self, carry: dict, state: PartialSchedule) -> Tensor:
        graph = build_graph(carry["obs"], carry["dist"], state.assigned, self.scale_invariant)
        h = self.encoder(graph)
        carry["h"] = h
        return self.agent_selector(h["agent"], h["state"])

    def task_logits(self, carry: dict, state: PartialSchedule, agent: Tensor) -> Tensor:
        h = carry["h"]
        h_t = h["task"][:, NUM_EVENTS:]
        return self.task_selector(h_t, h["agent"][state.rows, agent].unsqueeze(1), h["state"])

    def advance(self, carry: dict, state: PartialSchedule, task: Tensor, agent: Tensor) -> None:
        rows = state.rows
        previous = state.last_task[rows, agent]
        placed = torch.where(state.active, task, -1)
        duration = carry["obs"]["estimated_durations"][rows, task, agent]
        carry["dist"] = schedule_pair(carry["dist"], placed, duration, previous, carry["lower"])
