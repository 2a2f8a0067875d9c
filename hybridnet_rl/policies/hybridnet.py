"""HybridNet: HetGAT encoder once per round, then an LSTM schedule propagator (Algorithm 1).

At each of the ``N`` steps the agent selector scores ``f_a([h_a || h_s])`` over the agents, the
task selector ``f_t([h_t || h_a* || h_s])`` over the eligible tasks of the chosen agent ``a*``
(see :mod:`~hybridnet_rl.policies.decoding` for the masks), and then, with
``x = [h_t* || h_a*]``, the state LSTM updates ``(h_s, c_s)`` and the agent LSTM updates the chosen
agent's ``(h, c)``. Each agent's ``(h, c)`` carries over between its picks (the reference restarts
the cell from the encoder every time, a bug); task embeddings stay fixed, as in the reference.

With ``dynamic_features`` the selectors also see the partial schedule, which the fixed embeddings
cannot: each agent's free time beyond the earliest-free real agent, and for each task on the
chosen agent its idle gap before it could start, its duration and its slack to its deadline
(capped at the horizon). They are times under the estimated durations in units of the row's mean
estimated duration (so they do not change with the time scale or the task count, and are of
order one), clipped to ``[-FEATURE_CLIP, FEATURE_CLIP]``: a slack of more than a few tasks'
durations is not urgent. Their projections start at zero, so a trained checkpoint extended with
them decodes exactly as before until they are trained (``trainer.init_checkpoint``).

With ``assignment_features`` the task selector also sees what giving each task to the chosen
agent costs the schedule, in the same units and clip: how much later it would finish there than
on the agent that could finish it first (a slow or busy agent for that task), and how far that
finish lies beyond the current makespan (the latest free time of a real agent). The fixed
embeddings and the features above see only the chosen agent; these compare it with the team.
Their projection starts at zero too (module :data:`ASSIGNMENT_MODULE`).

With ``learning_features`` the selectors also see what practice is worth
(:mod:`~hybridnet_rl.policies.learning`): the task selector, each task's saving over the later
rounds if the chosen agent executes it now, its gap to the learning curve's asymptote and the
rounds left; the agent selector, each agent's largest such saving among the unscheduled tasks
and the rounds left. Their projections start at zero too (module :data:`LEARNING_MODULE`).

The selectors are one-hidden-layer MLPs by default. A single linear layer (``selector_hidden=0``,
the reference) adds the same ``h_a* / h_s`` term to every task's logit, which cancels in the
softmax: the task choice could then not depend on the agent, against the paper's
``pi(task | agent, state)``.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from hybridnet_rl import step_kernels
from hybridnet_rl.policies.base import SchedulingPolicy, register_policy
from hybridnet_rl.policies.decoding import agent_durations, deadline_limit, earliest_finish
from hybridnet_rl.policies.graph import NUM_EVENTS, build_graph, initial_distances, time_scale
from hybridnet_rl.policies.learning import (
    LEARNING_AGENT_FEATURES,
    LEARNING_TASK_FEATURES,
    agent_features,
    cell_features,
)
from hybridnet_rl.policies.products import parameter_products
from hybridnet_rl.problem.partial import PartialSchedule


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

    def head_layers(self) -> list[tuple[Tensor, Tensor]]:
        """``(weight, bias)`` of the head's linear layers, each after a ReLU, for
        :func:`score_with` (a decode step calls the head without the modules' overhead)."""
        return [(lin.weight, lin.bias) for lin in self.head if isinstance(lin, nn.Linear)]

    def forward(self, *xs: torch.Tensor) -> torch.Tensor:
        return self.score(sum(self.project(i, x) for i, x in enumerate(xs)))


def score_with(layers: list[tuple[Tensor, Tensor]], pre: Tensor) -> Tensor:
    """:meth:`Selector.score` from its :meth:`~Selector.head_layers`. Overwrites ``pre`` (a
    step's own sum: the ReLU in place saves a pass over its ``[R, N, hidden]`` elements)."""
    for weight, bias in layers:
        pre = F.linear(torch.relu_(pre), weight, bias)
    return pre.squeeze(-1)


#: Features of each task on the chosen agent (``dynamic_features``): idle gap, duration, slack.
TASK_FEATURES = 3
#: Bound of the dynamic features, in mean durations.
FEATURE_CLIP = 4.0
#: Parameters of the dynamic features live under this module name (zero at initialization).
DYNAMIC_MODULE = "dynamic"
#: Features of each task on the chosen agent (``assignment_features``): regret, makespan growth.
ASSIGNMENT_FEATURES = 2
#: Parameters of the assignment features live under this module name (zero at initialization).
ASSIGNMENT_MODULE = "assignment"
#: Parameters of the learning features live under this module name (zero at initialization).
LEARNING_MODULE = "learning"


def _zero_linear(inputs: int, outputs: int) -> nn.Linear:
    layer = nn.Linear(inputs, outputs, bias=False)
    nn.init.zeros_(layer.weight)
    return layer


def _in_durations(carry: dict, features: Tensor) -> Tensor:
    """``[R, N, F]`` times in units of the row's mean duration, clipped to ``±FEATURE_CLIP``."""
    return (features * carry["per_duration"].unsqueeze(-1)).clamp(-FEATURE_CLIP, FEATURE_CLIP)


def _cell_weights(cell: nn.LSTMCell) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """What ``cell(x, (h, c))`` passes to ``torch.lstm_cell`` after ``(h, c)``: calling it
    directly skips the module's checks and hooks (about 10 us a call)."""
    return cell.weight_ih, cell.weight_hh, cell.bias_ih, cell.bias_hh


def _fused(x: Tensor) -> bool:
    """Whether a step's selector hidden layers run as one compiled pass each (float32 on the
    CPU with the kernels, and no graph to record: the passes are not differentiable)."""
    return x.dtype == torch.float32 and not torch.is_grad_enabled() and step_kernels.available(x)


def _after_relu(layers: list[tuple[Tensor, Tensor]], hidden: Tensor) -> Tensor:
    """:func:`score_with` from a hidden layer whose ReLU is already applied."""
    (weight, bias), *rest = layers
    return score_with(rest, F.linear(hidden, weight, bias))


@register_policy("hybridnet")
class HybridNetPolicy(SchedulingPolicy):
    """The HybridNet scheduling policy.

    Args:
        lstm_dim: LSTM size; the encoder outputs ``2 * lstm_dim`` per node, split into
            ``(h, c)`` (paper: 32).
        selector_hidden: hidden width of the selectors (0 = linear, as the reference).
        **common: the encoder sizes and decoding options of :class:`SchedulingPolicy`.
    """

    enc_keys = ("task_embedding", "agent_embedding", "state_embedding")

    def __init__(self, lstm_dim: int = 32, selector_hidden: int = 64, **common) -> None:
        super().__init__(**common)
        self.lstm_dim = lstm_dim
        self.encoder = self.make_encoder(2 * lstm_dim)
        self.agent_selector = Selector((lstm_dim, lstm_dim), selector_hidden)
        self.task_selector = Selector((lstm_dim, lstm_dim, lstm_dim), selector_hidden)
        self.state_lstm = nn.LSTMCell(2 * lstm_dim, lstm_dim)
        self.agent_lstm = nn.LSTMCell(2 * lstm_dim, lstm_dim)
        if self.dynamic_features:
            width = selector_hidden or 1
            self.dynamic = nn.ModuleDict(
                {"agent": _zero_linear(1, width), "task": _zero_linear(TASK_FEATURES, width)}
            )
        if self.assignment_features:
            self.assignment = _zero_linear(ASSIGNMENT_FEATURES, selector_hidden or 1)
        if self.learning_features:
            width = selector_hidden or 1
            self.learning = nn.ModuleDict(
                {
                    "agent": _zero_linear(LEARNING_AGENT_FEATURES, width),
                    "task": _zero_linear(LEARNING_TASK_FEATURES, width),
                }
            )

    def encode(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        h = self.encoder(
            build_graph(obs, initial_distances(obs), scale_invariant=self.scale_invariant)
        )
        return {
            "task_embedding": h["task"][:, NUM_EVENTS:],
            "agent_embedding": h["agent"],
            "state_embedding": h["state"][:, 0],
        }

    def _state_weight(self) -> Tensor:
        """The agent selector's and the task selector's projections of ``h_s`` in one matmul
        (concatenated output columns: each column is the product it was alone)."""
        parts = (self.agent_selector.parts[1].weight, self.task_selector.parts[2].weight)
        return torch.cat(parts)

    def start_decoding(self, obs: dict, enc: dict, state: PartialSchedule) -> dict:
        split = self.lstm_dim
        h_t = enc["task_embedding"][..., :split]
        rows, tasks = h_t.shape[:2]
        h_s, c_s = enc["state_embedding"].split(split, -1)
        agent_first = self.agent_selector.parts[0]
        carry = dict(
            h_t=h_t.reshape(rows * tasks, split),
            h_s=h_s,
            c_s=c_s,
            task_base=state.rows * tasks,
            agent_base=state.rows * enc["agent_embedding"].shape[1],
            pre=self.task_selector.project(0, h_t),  # fixed over the decoding
            # the parameters a step reads, looked up once
            agent_first=(agent_first.weight, agent_first.bias),
            task_agent=self.task_selector.parts[1].weight,
            state_weight=parameter_products(self, "state_weight", self._state_weight),
            agent_head=self.agent_selector.head_layers(),
            task_head=self.task_selector.head_layers(),
            state_cell=_cell_weights(self.state_lstm),
            agent_cell=_cell_weights(self.agent_lstm),
        )
        if self.dynamic_features or self.assignment_features or self.learning_features:
            carry["per_duration"] = 1.0 / time_scale(obs).unsqueeze(-1)  # [R, 1]
        if self.learning_features:
            cells, carry["later"] = cell_features(obs, carry["per_duration"], FEATURE_CLIP)
            carry["learn_grid"] = cells  # [R, M, N, 3]
            carry["learn_cells"] = cells.flatten(0, 1)  # [R * M, N, 3], a view (contiguous)
            carry["learn_agent"] = self.learning["agent"].weight
            carry["learn_task"] = self.learning["task"].weight.t().contiguous()
        if self.dynamic_features:
            carry["limit"] = deadline_limit(obs)
            carry["dynamic_agent"] = self.dynamic["agent"].weight
            # [3, width]: addmm_ with the features' rows is one pass, F.linear's a copy and two
            carry["dynamic_task"] = self.dynamic["task"].weight.t().contiguous()
        if self.assignment_features:
            carry["by_agent"] = agent_durations(state)
            carry["assignment"] = self.assignment.weight.t().contiguous()
        features = self.dynamic_features or self.assignment_features
        carry["clip"] = np.float32(FEATURE_CLIP)
        fusable = _fused(carry["pre"]) and carry["agent_head"] and carry["task_head"]
        fused = fusable and not self.learning_features  # the fused layers know no learning ones
        if (features and step_kernels.available(h_t)) or fused:
            self._lasting_views(carry, state, features)
        if fused:
            self._start_fused(carry, state)
        # every agent's (h, c) side by side, so that one index picks both and one copy sets both
        self._set_agents(carry, enc["agent_embedding"].clone())
        return carry

    def _lasting_views(self, carry: dict, state: PartialSchedule, features: bool) -> None:
        """The numpy views of what the compiled steps read over the whole decoding, made once:
        ``kernel_times``, the schedule's release and free times (views of buffers that the
        state updates in place; zeros when it keeps none, as nothing reads them then), and
        ``kernel_fixed``, what the compiled features read that does not change, with typed
        stand-ins for what is off (the kernels do not touch them)."""
        view, pre = step_kernels.np_view, carry["pre"]
        if state.durations is not None:
            times = (state.release(), state.agent_free)
        else:
            times = (pre.new_zeros(pre.shape[:2]), pre.new_zeros(state.agent_mask.shape))
        carry["kernel_times"] = tuple(view(t) for t in times)
        if features:
            none = state.agent_mask.new_zeros(1, 1, 1, dtype=carry["per_duration"].dtype)
            fixed = (
                state.durations if self.dynamic_features else none,
                carry["limit"] if self.dynamic_features else none[0],
                carry["by_agent"] if self.assignment_features else none,
                state.agent_mask,
                carry["per_duration"],
            )
            carry["none"] = none
        else:
            none = pre.new_zeros(1, 1)
            fixed = (none.view(1, 1, 1), none, none.view(1, 1, 1), state.agent_mask, none)
        carry["kernel_fixed"] = tuple(view(t.contiguous()) for t in fixed)

    def _start_fused(self, carry: dict, state: PartialSchedule) -> None:
        """What the fused hidden layers read and write besides :meth:`_lasting_views`: buffers
        of their own (nothing keeps them: no graph is recorded), typed stand-ins for the
        weights of the features that are off."""
        view, pre = step_kernels.np_view, carry["pre"]
        rows, tasks, width = pre.shape
        none = pre.new_zeros(1, 1)
        dynamic = self.dynamic_features
        agent_weight = carry["dynamic_agent"].t().contiguous() if dynamic else none
        # (release, free, real agents, per duration, agent weight)
        carry["kernel_state"] = (
            *carry["kernel_times"], *carry["kernel_fixed"][3:], view(agent_weight)
        )  # fmt: skip
        carry["kernel_weights"] = tuple(
            view(w)
            for w in (
                carry["dynamic_task"] if dynamic else none,
                carry["assignment"] if self.assignment_features else none,
            )
        )
        carry["kernel_pre"] = view(pre)
        agents = state.agent_mask.shape[1]
        scratch = {"agent": pre.new_empty(rows, agents, width), "task": torch.empty_like(pre)}
        carry["scratch"] = {key: (view(t), t) for key, t in scratch.items()}

    def _set_agents(self, carry: dict, agents: Tensor) -> None:
        carry["agents"], carry["h_a"] = agents, agents[..., : self.lstm_dim]
        carry["agent_rows"] = agents.flatten(0, 1)

    def agent_logits(self, carry: dict, state: PartialSchedule) -> Tensor:
        for_agents, carry["state_task"] = F.linear(carry["h_s"], carry["state_weight"]).chunk(2, -1)
        pre = F.linear(carry["h_a"], *carry["agent_first"])
        if "scratch" in carry:
            view, (out, hidden) = step_kernels.np_view, carry["scratch"]["agent"]
            _, free, real, per_duration, weight = carry["kernel_state"]
            step_kernels.agent_pre_kernel(
                view(pre), view(for_agents), free, real, per_duration, carry["clip"],
                self.dynamic_features, weight, out,
            )  # fmt: skip
            return _after_relu(carry["agent_head"], hidden)
        pre = pre + for_agents.unsqueeze(1)
        if self.dynamic_features:
            if "kernel_fixed" in carry:
                features = pre.new_empty(*state.agent_free.shape, 1)
                step_kernels.agent_features_kernel(
                    carry["kernel_times"][1], *carry["kernel_fixed"][3:], carry["clip"],
                    step_kernels.np_view(features),
                )  # fmt: skip
            else:
                features = self._agent_features(carry, state)
            pre = pre + F.linear(features, carry["dynamic_agent"])
        if self.learning_features:
            features = agent_features(carry["learn_grid"], carry["later"], state.open)
            pre = pre + F.linear(features, carry["learn_agent"])
        return score_with(carry["agent_head"], pre)

    @staticmethod
    def _agent_features(carry: dict, state: PartialSchedule) -> Tensor:
        """``[R, M, 1]``: each agent's free time beyond the earliest-free real agent's."""
        free = state.agent_free
        first = torch.where(state.agent_mask, free, float("inf")).amin(-1, keepdim=True)
        return ((free - first) * carry["per_duration"]).clamp(max=FEATURE_CLIP).unsqueeze(-1)

    @staticmethod
    def _task_features(carry: dict, state: PartialSchedule, agent: Tensor) -> Tensor:
        """``[R, N, 3]`` of each task on ``agent``: idle gap, duration, slack (see the module)."""
        free = state.agent_free.gather(1, agent.unsqueeze(-1))  # [R, 1]
        start = torch.maximum(state.release(), free)
        index = agent.view(-1, 1, 1).expand(-1, start.shape[1], 1)
        duration = state.durations.gather(2, index).squeeze(-1)
        features = torch.stack([start - free, duration, carry["limit"] - start - duration], -1)
        return _in_durations(carry, features)

    @staticmethod
    def _assignment_features(carry: dict, state: PartialSchedule, agent: Tensor) -> Tensor:
        """``[R, N, 2]`` of each task on ``agent``: finish beyond the earliest finish on any
        agent, and beyond the current makespan (see the module)."""
        finish = earliest_finish(state, carry["by_agent"])  # [R, M, N], inf on padded agents
        own = finish.gather(1, agent.view(-1, 1, 1).expand(-1, 1, finish.shape[2])).squeeze(1)
        makespan = torch.where(state.agent_mask, state.agent_free, 0.0).amax(-1, keepdim=True)
        features = torch.stack([own - finish.amin(1), own - makespan], -1)
        return _in_durations(carry, features)

    def task_logits(self, carry: dict, state: PartialSchedule, agent: Tensor) -> Tensor:
        at = carry["agent_at"] = carry["agent_base"] + agent
        chosen = carry["agent_rows"].index_select(0, at)
        h_sel, c_sel = chosen.chunk(2, -1)
        carry["h_sel"], carry["c_sel"] = h_sel, c_sel
        pre = F.linear(h_sel, carry["task_agent"]) + carry["state_task"]
        if "scratch" in carry:
            view, (out, hidden) = step_kernels.np_view, carry["scratch"]["task"]
            release, free, *_ = carry["kernel_state"]
            step_kernels.task_pre_kernel(
                carry["kernel_pre"], view(pre), view(agent), release, free,
                *carry["kernel_fixed"], carry["clip"], self.dynamic_features,
                self.assignment_features, *carry["kernel_weights"], out,
            )  # fmt: skip
            return _after_relu(carry["task_head"], hidden)
        pre = carry["pre"] + pre.unsqueeze(1)
        if self.dynamic_features or self.assignment_features:
            dynamic, assignment = self._all_task_features(carry, state, agent)
        if self.dynamic_features:
            pre.view(-1, pre.shape[-1]).addmm_(
                dynamic.view(-1, TASK_FEATURES), carry["dynamic_task"]
            )
        if self.assignment_features:
            pre.view(-1, pre.shape[-1]).addmm_(
                assignment.view(-1, ASSIGNMENT_FEATURES), carry["assignment"]
            )
        if self.learning_features:
            features = carry["learn_cells"].index_select(0, at)  # [R, N, 3]
            pre.view(-1, pre.shape[-1]).addmm_(
                features.view(-1, LEARNING_TASK_FEATURES), carry["learn_task"]
            )
        return score_with(carry["task_head"], pre)

    def _all_task_features(
        self, carry: dict, state: PartialSchedule, agent: Tensor
    ) -> tuple[Tensor | None, Tensor | None]:
        """:meth:`_task_features` and :meth:`_assignment_features` where enabled (else
        ``None``), both in one compiled pass where the kernels run."""
        dynamic, assignment = self.dynamic_features, self.assignment_features
        if "kernel_fixed" not in carry:
            return (
                self._task_features(carry, state, agent) if dynamic else None,
                self._assignment_features(carry, state, agent) if assignment else None,
            )
        rows, tasks = state.task_mask.shape
        release = state.release()
        task_out = release.new_empty(rows, tasks, TASK_FEATURES) if dynamic else carry["none"]
        assign_out = (
            release.new_empty(rows, tasks, ASSIGNMENT_FEATURES) if assignment else carry["none"]
        )
        view = step_kernels.np_view
        step_kernels.task_features_kernel(
            view(agent), *carry["kernel_times"], *carry["kernel_fixed"],
            carry["clip"], dynamic, assignment, view(task_out), view(assign_out),
        )  # fmt: skip
        return (task_out if dynamic else None, assign_out if assignment else None)

    def advance(self, carry: dict, state: PartialSchedule, task: Tensor, agent: Tensor) -> None:
        # rows that are done update their states too: nothing reads them any more
        h_sel = carry["h_sel"]
        h_task = carry["h_t"].index_select(0, carry["task_base"] + task)
        x = torch.cat([h_task, h_sel], dim=-1)
        carry["h_s"], carry["c_s"] = torch.lstm_cell(
            x, (carry["h_s"], carry["c_s"]), *carry["state_cell"]
        )
        new = torch.cat(torch.lstm_cell(x, (h_sel, carry["c_sel"]), *carry["agent_cell"]), -1)
        if torch.is_grad_enabled():  # the old states are in the graph: a new tensor
            rows = carry["agent_rows"].index_copy(0, carry["agent_at"], new)
            self._set_agents(carry, rows.view_as(carry["agents"]))
        else:
            carry["agent_rows"].index_copy_(0, carry["agent_at"], new)
