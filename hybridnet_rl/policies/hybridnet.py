"""HybridNet: HetGAT encoder once per round, then an LSTM schedule propagator (Algorithm 1).

At each of the ``N`` steps the agent selector scores ``f_a([h_a || h_s])`` over the agents, the
task selector ``f_t([h_t || h_a* || h_s])`` over the eligible tasks of the chosen agent ``a*``
(see :mod:`~hybridnet_rl.policies.decoding` for the masks), and then, with
``x = [h_t* || h_a*]``, the state LSTM updates ``(h_s, c_s)`` and the agent LSTM updates the chosen
agent's ``(h, c)``. Each agent's ``(h, c)`` carries over between its picks (the reference restarts
the cell from the encoder every time, a bug); task embeddings stay fixed, as in the reference.

The selectors are one-hidden-layer MLPs by default. A single linear layer (``selector_hidden=0``,
the reference) adds the same ``h_a* / h_s`` term to every task's logit, which cancels in the
softmax: the task choice could then not depend on the agent, against the paper's
``pi(task | agent, state)``.
"""

from __future__ import annotations

import torch
from torch import nn

from hybridnet_rl.policies.base import DEFAULT_NUM_SAMPLES, SchedulingPolicy
from hybridnet_rl.policies.decoding import Decoded, ScheduleState, check_forced, pick
from hybridnet_rl.policies.graph import NUM_EVENTS, build_graph, initial_distances
from hybridnet_rl.policies.hetgat import HetGATEncoder


class Selector(nn.Module):
    """Scores ``[x_1 || ... || x_p]`` with an MLP whose first layer is split per part.

    The split lets a part that is fixed over the decoding (the task embeddings) be projected once
    and broadcast against the parts that change.

    Args:
        dims: size of each part.
        hidden: hidden width; 0 = a single linear layer.
        depth: number of hidden layers (>= 1 when ``hidden > 0``).
    """

    def __init__(self, dims: tuple[int, ...], hidden: int, depth: int = 1):
        super().__init__()
        width = hidden or 1
        self.parts = nn.ModuleList(nn.Linear(d, width, bias=i == 0) for i, d in enumerate(dims))
        layers: list[nn.Module] = []
        for _ in range(max(depth - 1, 0) if hidden else 0):
            layers += [nn.ReLU(), nn.Linear(hidden, hidden)]
        if hidden:
            layers += [nn.ReLU(), nn.Linear(hidden, 1)]
        self.head = nn.Sequential(*layers)

    def project(self, part: int, x: torch.Tensor) -> torch.Tensor:
        return self.parts[part](x)

    def score(self, pre: torch.Tensor) -> torch.Tensor:
        """Logits from the summed part projections ``pre`` ``[..., width]``."""
        return self.head(pre).squeeze(-1)

    def forward(self, *xs: torch.Tensor) -> torch.Tensor:
        return self.score(sum(self.project(i, x) for i, x in enumerate(xs)))


class HybridNetPolicy(SchedulingPolicy):
    """The HybridNet scheduling policy.

    Args:
        hidden_dim: per-head hidden size of the encoder (paper: 64).
        num_heads: encoder attention heads (paper: 8; reference code: 4).
        num_layers: encoder layers (paper: 3).
        lstm_dim: LSTM size; the encoder outputs ``2 * lstm_dim`` per node, split into
            ``(h, c)`` (paper: 32).
        selector_hidden: hidden width of the selectors (0 = linear, as the reference).
        deadline_mask, semantics, num_samples: see :class:`SchedulingPolicy`.
    """

    name = "hybridnet"
    enc_keys = ("task_embedding", "agent_embedding", "state_embedding")

    def __init__(
        self,
        hidden_dim: int = 64,
        num_heads: int = 8,
        num_layers: int = 3,
        lstm_dim: int = 32,
        selector_hidden: int = 64,
        deadline_mask: bool = False,
        semantics: str = "exact",
        num_samples: int = DEFAULT_NUM_SAMPLES,
    ) -> None:
        super().__init__(deadline_mask, semantics, num_samples)
        self.config = dict(
            hidden_dim=hidden_dim,
            num_heads=num_heads,
            num_layers=num_layers,
            lstm_dim=lstm_dim,
            selector_hidden=selector_hidden,
            deadline_mask=deadline_mask,
            semantics=semantics,
            num_samples=num_samples,
        )
        self.lstm_dim = lstm_dim
        self.encoder = HetGATEncoder(hidden_dim, 2 * lstm_dim, num_heads, num_layers)
        self.agent_selector = Selector((lstm_dim, lstm_dim), selector_hidden)
        self.task_selector = Selector((lstm_dim, lstm_dim, lstm_dim), selector_hidden)
        self.state_lstm = nn.LSTMCell(2 * lstm_dim, lstm_dim)
        self.agent_lstm = nn.LSTMCell(2 * lstm_dim, lstm_dim)

    def encode(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        h = self.encoder(build_graph(obs, initial_distances(obs)))
        return {
            "task_embedding": h["task"][:, NUM_EVENTS:],
            "agent_embedding": h["agent"],
            "state_embedding": h["state"][:, 0],
        }

    def decode_rows(self, obs, enc, mode, action=None, generator=None) -> Decoded:
        split = self.lstm_dim
        h_t = enc["task_embedding"][..., :split]
        h_a, c_a = enc["agent_embedding"].split(split, -1)
        h_s, c_s = enc["state_embedding"].split(split, -1)
        state = ScheduleState(obs, self.deadline_mask)
        forced = check_forced(action, state) if mode == "teacher" else None
        rows, (r, n, m) = state.rows, obs["estimated_durations"].shape
        agent_ids = torch.arange(m, device=h_t.device)
        task_pre = self.task_selector.project(0, h_t)  # fixed over the decoding
        lp_a = lp_t = ent = h_t.new_zeros(r)
        pairs = []
        for step in range(n):
            active = state.active(step)
            agent_ok, task_ok = state.masks()
            f_agent = f_task = None
            if forced is not None:
                f_task, f_agent = forced[:, step, 0].clamp(min=0), forced[:, step, 1].clamp(min=0)
            logits = self.agent_selector(h_a, h_s.unsqueeze(1))
            agent, lpa, ea = pick(logits, agent_ok, mode, f_agent, generator)
            h_sel, c_sel = h_a[rows, agent], c_a[rows, agent]
            pre = self.task_selector.project(1, h_sel) + self.task_selector.project(2, h_s)
            logits = self.task_selector.score(task_pre + pre.unsqueeze(1))
            task, lpt, et = pick(logits, task_ok[rows, :, agent], mode, f_task, generator)
            zero = torch.zeros_like(lpa)
            lp_a = lp_a + torch.where(active, lpa, zero)
            lp_t = lp_t + torch.where(active, lpt, zero)
            ent = ent + torch.where(active, ea + et, zero)
            x = torch.cat([h_t[rows, task], h_sel], dim=-1)
            new_hs, new_cs = self.state_lstm(x, (h_s, c_s))
            new_ha, new_ca = self.agent_lstm(x, (h_sel, c_sel))
            keep = active.unsqueeze(-1)
            h_s, c_s = torch.where(keep, new_hs, h_s), torch.where(keep, new_cs, c_s)
            chosen = ((agent_ids == agent.unsqueeze(-1)) & keep).unsqueeze(-1)
            h_a = torch.where(chosen, new_ha.unsqueeze(1), h_a)
            c_a = torch.where(chosen, new_ca.unsqueeze(1), c_a)
            state.place(task, agent, active)
            pairs.append(torch.where(keep, torch.stack([task, agent], -1), -1))
        return Decoded(torch.stack(pairs, 1), lp_a, lp_t, ent)
