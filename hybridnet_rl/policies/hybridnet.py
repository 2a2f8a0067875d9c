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
from torch import Tensor, nn

from hybridnet_rl.policies.base import SchedulingPolicy
from hybridnet_rl.policies.graph import NUM_EVENTS, build_graph, initial_distances
from hybridnet_rl.solvers.partial import PartialSchedule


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
        lstm_dim: LSTM size; the encoder outputs ``2 * lstm_dim`` per node, split into
            ``(h, c)`` (paper: 32).
        selector_hidden: hidden width of the selectors (0 = linear, as the reference).
        **common: the encoder sizes and decoding options of :class:`SchedulingPolicy`.
    """

    name = "hybridnet"
    enc_keys = ("task_embedding", "agent_embedding", "state_embedding")

    def __init__(self, lstm_dim: int = 32, selector_hidden: int = 64, **common) -> None:
        super().__init__(**common)
        self.lstm_dim = lstm_dim
        self.encoder = self.make_encoder(2 * lstm_dim)
        self.agent_selector = Selector((lstm_dim, lstm_dim), selector_hidden)
        self.task_selector = Selector((lstm_dim, lstm_dim, lstm_dim), selector_hidden)
        self.state_lstm = nn.LSTMCell(2 * lstm_dim, lstm_dim)
        self.agent_lstm = nn.LSTMCell(2 * lstm_dim, lstm_dim)

    def encode(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        h = self.encoder(
            build_graph(obs, initial_distances(obs), scale_invariant=self.scale_invariant)
        )
        return {
            "task_embedding": h["task"][:, NUM_EVENTS:],
            "agent_embedding": h["agent"],
            "state_embedding": h["state"][:, 0],
        }

    def start_decoding(self, obs: dict, enc: dict, state: PartialSchedule) -> dict:
        split = self.lstm_dim
        h_t = enc["task_embedding"][..., :split]
        h_a, c_a = enc["agent_embedding"].split(split, -1)
        h_s, c_s = enc["state_embedding"].split(split, -1)
        agent_ids = torch.arange(h_a.shape[1], device=h_t.device)
        task_pre = self.task_selector.project(0, h_t)  # fixed over the decoding
        return dict(h_t=h_t, h_a=h_a, c_a=c_a, h_s=h_s, c_s=c_s, ids=agent_ids, pre=task_pre)

    def agent_logits(self, carry: dict, state: PartialSchedule) -> Tensor:
        return self.agent_selector(carry["h_a"], carry["h_s"].unsqueeze(1))

    def task_logits(self, carry: dict, state: PartialSchedule, agent: Tensor) -> Tensor:
        h_sel = carry["h_sel"] = carry["h_a"][state.rows, agent]
        carry["c_sel"] = carry["c_a"][state.rows, agent]
        pre = self.task_selector.project(1, h_sel) + self.task_selector.project(2, carry["h_s"])
        return self.task_selector.score(carry["pre"] + pre.unsqueeze(1))

    def advance(self, carry: dict, state: PartialSchedule, task: Tensor, agent: Tensor) -> None:
        h_sel = carry["h_sel"]
        x = torch.cat([carry["h_t"][state.rows, task], h_sel], dim=-1)
        h_s, c_s = carry["h_s"], carry["c_s"]
        new_hs, new_cs = self.state_lstm(x, (h_s, c_s))
        new_ha, new_ca = self.agent_lstm(x, (h_sel, carry["c_sel"]))
        keep = state.active.unsqueeze(-1)
        carry["h_s"], carry["c_s"] = torch.where(keep, new_hs, h_s), torch.where(keep, new_cs, c_s)
        chosen = ((carry["ids"] == agent.unsqueeze(-1)) & keep).unsqueeze(-1)
        carry["h_a"] = torch.where(chosen, new_ha.unsqueeze(1), carry["h_a"])
        carry["c_a"] = torch.where(chosen, new_ca.unsqueeze(1), carry["c_a"])
