"""The heterogeneous scheduling graph (docs/reference-semantics.md §4), dense and batched.

Node types (padding rows are masked out):

* ``task`` ``[B, N + 2]``: index 0 the origin event ``s0``, 1 the end event ``f0``, ``2 + i`` task
  ``i`` (the STN's first ``N + 2`` nodes, so temporal edges read straight off the distances).
* ``agent`` ``[B, M]``; ``state`` ``[B, 1]``.

Edge types, each a dense adjacency ``[B, n_dst, n_src]`` (and features ``[B, n_dst, n_src, e]``):
``temporal`` task->task, complete with self-loops, feature the STN distance from source to
destination start event; ``assigned_to`` task->agent from both events to every agent and from each
scheduled task to its agent; ``take_time`` task->agent and its reverse ``use_time`` for every
unscheduled task and agent, features ``[duration, log1p(repetitions), estimator std]``; ``com``
agent->agent complete; ``tin`` task->state, ``win`` agent->state and the ``sin`` state self-loop.

Normalization (the reference feeds raw values such as 500): every time (durations, distances,
estimator std, agent load) is divided by the problem's time scale ``T`` = the mean estimated
duration over its real (task, agent) cells, so a typical duration is about 1 whatever the units.
Counts are divided by the task count ``N`` (agent counts by ``M``), repetitions enter as
``log1p(n)``.

Scale-invariant features (``scale_invariant=True``, the policies' option of that name; off in
every shipped checkpoint): the STN distances are divided by the problem's horizon ``H``
instead of ``T``, and the estimator std by its value before any repetition
(``ESTIMATOR_STD0``) instead of ``T``. Distances then lie in ``[-1, 1]`` (every event is at
most ``H`` after another in a consistent network), whatever the task count: divided by ``T``
they grow with it (the horizon and the deadlines of generated problems grow like ``N``), so a
policy trained on 10 tasks sees values at 200 tasks it never saw. Every feature is then also
unchanged when all times of a problem (durations, deadlines, waits, horizon) are multiplied
by one factor; by default the estimator std, a constant of the estimator in time units, is
not.

Features (in order):

* task: scheduled (1 for the events, as in the reference), unscheduled, event, then for an
  unscheduled task min, max - min, mean and population std of its durations over the agents
  (``d, 0, d, 0`` once scheduled with duration ``d``, zeros for the events), has-deadline.
* agent: tasks assigned / N, summed durations of its tasks / (T N), is-human.
* state: fraction of tasks scheduled, 1 / N, 1 / M, fraction of agents that are human.

Only observable keys are read: ``estimated_durations`` (never the true ``durations``),
``repetitions``, masks, deadlines, waits and the horizon.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch

from hybridnet_rl.constants import ESTIMATOR_STD0
from hybridnet_rl.policies.stn import floyd_warshall, stn_weights
from hybridnet_rl.problem.humans import estimator_std

if TYPE_CHECKING:
    from torch_geometric.data import HeteroData

#: Problem keys a policy may read (true ``durations`` are hidden in stochastic mode).
OBS_KEYS: tuple[str, ...] = (
    "estimated_durations",
    "task_mask",
    "agent_mask",
    "deadline",
    "wait",
    "wait_mask",
    "is_human",
    "repetitions",
    "horizon",
)
NODE_TYPES: tuple[str, ...] = ("task", "agent", "state")
NODE_DIMS: dict[str, int] = {"task": 8, "agent": 3, "state": 4}
#: relation -> (source type, destination type, edge-feature size; 0 = none)
RELATIONS: dict[str, tuple[str, str, int]] = {
    "temporal": ("task", "task", 1),
    "assigned_to": ("task", "agent", 0),
    "take_time": ("task", "agent", 3),
    "use_time": ("agent", "task", 3),
    "com": ("agent", "agent", 0),
    "tin": ("task", "state", 0),
    "win": ("agent", "state", 0),
    "sin": ("state", "state", 0),
}
NUM_EVENTS = 2


@dataclass
class HetGraph:
    """A batch of heterogeneous graphs in dense form.

    Attributes:
        x: node type -> features ``[B, n, NODE_DIMS[type]]`` (zeros on padding).
        mask: node type -> ``[B, n]`` bool, real nodes.
        adj: relation -> ``[B, n_dst, n_src]`` bool, edge ``src -> dst`` present.
        edge_attr: relation -> ``[B, n_dst, n_src, e]`` for relations with edge features.
    """

    x: dict[str, torch.Tensor]
    mask: dict[str, torch.Tensor]
    adj: dict[str, torch.Tensor]
    edge_attr: dict[str, torch.Tensor]


def _estimator_std(obs: dict[str, torch.Tensor]) -> torch.Tensor:
    """``[B, N, M]`` std of the Learning Curve Estimator (humans only; robots are exact)."""
    std = estimator_std(obs["repetitions"]).to(obs["estimated_durations"].dtype)
    return std * obs["is_human"].unsqueeze(-2)


def time_scale(obs: dict[str, torch.Tensor]) -> torch.Tensor:
    """``[B]`` mean estimated duration over the real (task, agent) cells."""
    cells = obs["task_mask"].unsqueeze(-1) & obs["agent_mask"].unsqueeze(-2)
    total = torch.where(cells, obs["estimated_durations"], 0.0).sum((-1, -2))
    return total / cells.sum((-1, -2)).clamp(min=1)


def initial_distances(obs: dict[str, torch.Tensor]) -> torch.Tensor:
    """STN distances ``[B, V, V]`` with nothing scheduled, from the estimated durations."""
    return floyd_warshall(stn_weights(obs))


def _task_features(
    obs: dict[str, torch.Tensor], assigned: torch.Tensor, scale: torch.Tensor
) -> torch.Tensor:
    est = obs["estimated_durations"] / scale.view(-1, 1, 1)
    b, n, _ = est.shape
    amask = obs["agent_mask"].unsqueeze(-2).expand_as(est)
    inf = float("inf")
    lo = torch.where(amask, est, inf).amin(-1)
    hi = torch.where(amask, est, -inf).amax(-1)
    m_real = amask.sum(-1).clamp(min=1)
    mean = torch.where(amask, est, 0.0).sum(-1) / m_real
    var = torch.where(amask, (est - mean.unsqueeze(-1)) ** 2, 0.0).sum(-1) / m_real
    scheduled = assigned >= 0
    d = est.gather(2, assigned.clamp(min=0).unsqueeze(-1)).squeeze(-1)
    zero = torch.zeros_like(d)
    stats = torch.stack(
        [
            torch.where(scheduled, d, lo),
            torch.where(scheduled, zero, hi - lo),
            torch.where(scheduled, d, mean),
            torch.where(scheduled, zero, var.sqrt()),
        ],
        dim=-1,
    )
    real = obs["task_mask"]
    flags = torch.stack([scheduled.to(est.dtype), (~scheduled).to(est.dtype), zero], dim=-1)
    deadline = torch.isfinite(obs["deadline"]).to(est.dtype).unsqueeze(-1)
    tasks = torch.cat([flags, stats, deadline], dim=-1) * real.unsqueeze(-1)
    event = est.new_zeros(b, NUM_EVENTS, NODE_DIMS["task"])
    event[..., 0] = 1.0
    event[..., 2] = 1.0
    return torch.cat([event, tasks], dim=1)


def build_graph(
    obs: dict[str, torch.Tensor],
    dist: torch.Tensor,
    assigned: torch.Tensor | None = None,
    scale_invariant: bool = False,
) -> HetGraph:
    """Build the graph batch from observations, STN distances and a partial schedule.

    Args:
        obs: the :data:`OBS_KEYS` tensors of a problem batch.
        dist: ``[B, 2N + 2, 2N + 2]`` STN distances (:func:`initial_distances` or updated).
        assigned: ``[B, N]`` agent of each scheduled task, ``-1`` if unscheduled; ``None`` = none.
        scale_invariant: distances relative to the horizon, the estimator std relative to its
            initial value (see the module docstring); ``False``: both relative to ``T``.
    """
    est = obs["estimated_durations"]
    b, n, m = est.shape
    tmask, amask = obs["task_mask"], obs["agent_mask"]
    if assigned is None:
        assigned = torch.full((b, n), -1, dtype=torch.long, device=est.device)
    scale = time_scale(obs)
    dist_scale = obs["horizon"].to(est.dtype) if scale_invariant else scale
    n_real = tmask.sum(-1).clamp(min=1).to(est.dtype)
    m_real = amask.sum(-1).clamp(min=1).to(est.dtype)
    scheduled = (assigned >= 0) & tmask
    node_mask = {
        "task": torch.cat([tmask.new_ones(b, NUM_EVENTS), tmask], dim=1),
        "agent": amask,
        "state": tmask.new_ones(b, 1),
    }
    onehot = (assigned.unsqueeze(-1) == torch.arange(m, device=est.device)) & scheduled[..., None]
    d_sched = torch.where(onehot, est, 0.0)
    agent_x = torch.stack(
        [
            onehot.sum(1).to(est.dtype) / n_real.unsqueeze(-1),
            d_sched.sum(1) / (scale * n_real).unsqueeze(-1),
            obs["is_human"].to(est.dtype),
        ],
        dim=-1,
    ) * amask.unsqueeze(-1)
    state_x = torch.stack(
        [
            scheduled.sum(-1).to(est.dtype) / n_real,
            1.0 / n_real,
            1.0 / m_real,
            (obs["is_human"] & amask).sum(-1).to(est.dtype) / m_real,
        ],
        dim=-1,
    ).unsqueeze(1)
    x = {"task": _task_features(obs, assigned, scale), "agent": agent_x, "state": state_x}

    tn = node_mask["task"]
    half = dist[:, : n + NUM_EVENTS, : n + NUM_EVENTS]
    temporal_adj = tn.unsqueeze(-1) & tn.unsqueeze(-2)
    temporal = torch.where(temporal_adj, half.transpose(1, 2) / dist_scale.view(-1, 1, 1), 0.0)
    no_events = tmask.new_zeros(b, NUM_EVENTS)
    assigned_to = torch.cat(
        [amask.unsqueeze(-1).expand(b, m, NUM_EVENTS), onehot.transpose(1, 2) & amask[..., None]],
        dim=-1,
    )
    unsched_nodes = torch.cat([no_events, tmask & ~scheduled], dim=1)
    take_adj = amask.unsqueeze(-1) & unsched_nodes.unsqueeze(-2)  # [B, M, N + 2]
    cell = torch.stack(
        [
            est / scale.view(-1, 1, 1),
            torch.log1p(obs["repetitions"].to(est.dtype)),
            _estimator_std(obs) / (ESTIMATOR_STD0 if scale_invariant else scale.view(-1, 1, 1)),
        ],
        dim=-1,
    )  # [B, N, M, 3]
    cell = torch.cat([cell.new_zeros(b, NUM_EVENTS, m, 3), cell], dim=1).transpose(1, 2)
    take = torch.where(take_adj.unsqueeze(-1), cell, 0.0)
    adj = {
        "temporal": temporal_adj,
        "assigned_to": assigned_to,
        "take_time": take_adj,
        "use_time": take_adj.transpose(1, 2),
        "com": amask.unsqueeze(-1) & amask.unsqueeze(-2),
        "tin": tn.unsqueeze(1),
        "win": amask.unsqueeze(1),
        "sin": tmask.new_ones(b, 1, 1),
    }
    edge_attr = {
        "temporal": temporal.unsqueeze(-1),
        "take_time": take,
        "use_time": take.transpose(1, 2),
    }
    return HetGraph(x=x, mask=node_mask, adj=adj, edge_attr=edge_attr)


def to_heterodata(graph: HetGraph, index: int) -> HeteroData:
    """Export problem ``index`` of a graph batch to a PyG ``HeteroData`` (padding removed).

    Edge types are ``(src, relation, dst)``; ``edge_attr`` is set where the relation has features.
    Needs the optional ``pyg`` extra (torch_geometric); the policies themselves do not.
    """
    try:
        from torch_geometric.data import HeteroData
    except ImportError as err:
        raise ImportError(
            "to_heterodata needs torch_geometric: pip install 'hybridnet-rl[pyg]'"
        ) from err
    data = HeteroData()
    remap = {}
    for kind in NODE_TYPES:
        keep = graph.mask[kind][index]
        data[kind].x = graph.x[kind][index][keep]
        remap[kind] = torch.cumsum(keep.long(), 0) - 1
    for rel, (src, dst, edim) in RELATIONS.items():
        dst_idx, src_idx = torch.nonzero(graph.adj[rel][index], as_tuple=True)
        store = data[src, rel, dst]
        store.edge_index = torch.stack([remap[src][src_idx], remap[dst][dst_idx]])
        if edim:
            store.edge_attr = graph.edge_attr[rel][index][dst_idx, src_idx]
    return data
