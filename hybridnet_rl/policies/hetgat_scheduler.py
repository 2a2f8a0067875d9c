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

from hybridnet_rl.policies.base import DEFAULT_NUM_SAMPLES, SchedulingPolicy
from hybridnet_rl.policies.decoding import Decoded, ScheduleState, check_forced, pick
from hybridnet_rl.policies.graph import NUM_EVENTS, build_graph, initial_distances
from hybridnet_rl.policies.hetgat import HetGATEncoder
from hybridnet_rl.policies.hybridnet import Selector
from hybridnet_rl.policies.stn import distance_floor, schedule_pair, stn_weights


class HetGATScheduler(SchedulingPolicy):
    """Step-based HetGAT scheduling policy.

    Args:
        hidden_dim: per-head hidden size of the encoder (64).
        num_heads: encoder attention heads (paper: 8; reference code: 4).
        num_layers: encoder layers (3).
        embed_dim: output size per node (reference: 32).
        selector_hidden: width of the selectors' two hidden layers (reference: 32).
        deadline_mask, semantics, num_samples: see :class:`SchedulingPolicy`.
    """

    name = "hetgat"
    enc_keys = ("stn_distance",)

    def __init__(
        self,
        hidden_dim: int = 64,
        num_heads: int = 8,
        num_layers: int = 3,
        embed_dim: int = 32,
        selector_hidden: int = 32,
        deadline_mask: bool = False,
        semantics: str = "exact",
        num_samples: int = DEFAULT_NUM_SAMPLES,
    ) -> None:
        super().__init__(deadline_mask, semantics, num_samples)
        self.config = dict(
            hidden_dim=hidden_dim,
            num_heads=num_heads,
            num_layers=num_layers,
            embed_dim=embed_dim,
            selector_hidden=selector_hidden,
            deadline_mask=deadline_mask,
            semantics=semantics,
            num_samples=num_samples,
        )
        self.encoder = HetGATEncoder(hidden_dim, embed_dim, num_heads, num_layers)
        self.agent_selector = Selector((embed_dim, embed_dim), selector_hidden, depth=2)
        self.task_selector = Selector((embed_dim,) * 3, selector_hidden, depth=2)

    def encode(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {"stn_distance": initial_distances(obs)}

    def decode_rows(self, obs, enc, mode, action=None, generator=None) -> Decoded:
        est = obs["estimated_durations"]
        weights = stn_weights(
            est,
            obs["task_mask"],
            obs["agent_mask"],
            obs["deadline"],
            obs["wait"],
            obs["wait_mask"],
            obs["horizon"],
        )
        lower = distance_floor(weights)
        dist = enc["stn_distance"]
        state = ScheduleState(obs, self.deadline_mask)
        forced = check_forced(action, state) if mode == "teacher" else None
        rows, (r, n, _) = state.rows, est.shape
        lp_a = lp_t = ent = est.new_zeros(r)
        pairs = []
        for step in range(n):
            active = state.active(step)
            agent_ok, task_ok = state.masks()
            h = self.encoder(build_graph(obs, dist, state.assigned))
            h_t, h_a, h_s = h["task"][:, NUM_EVENTS:], h["agent"], h["state"]
            f_agent = f_task = None
            if forced is not None:
                f_task, f_agent = forced[:, step, 0].clamp(min=0), forced[:, step, 1].clamp(min=0)
            logits = self.agent_selector(h_a, h_s)
            agent, lpa, ea = pick(logits, agent_ok, mode, f_agent, generator)
            logits = self.task_selector(h_t, h_a[rows, agent].unsqueeze(1), h_s)
            task, lpt, et = pick(logits, task_ok[rows, :, agent], mode, f_task, generator)
            zero = torch.zeros_like(lpa)
            lp_a = lp_a + torch.where(active, lpa, zero)
            lp_t = lp_t + torch.where(active, lpt, zero)
            ent = ent + torch.where(active, ea + et, zero)
            previous = state.last_task[rows, agent]
            placed = torch.where(active, task, -1)
            dist = schedule_pair(dist, placed, est[rows, task, agent], previous, lower)
            state.place(task, agent, active)
            pairs.append(torch.where(active.unsqueeze(-1), torch.stack([task, agent], -1), -1))
        return Decoded(torch.stack(pairs, 1), lp_a, lp_t, ent)
