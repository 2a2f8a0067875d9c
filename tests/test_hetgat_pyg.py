"""The dense HetGAT agrees with a per-edge PyG HeteroConv formulation sharing its weights.

Needs the optional ``pyg`` extra (``pip install -e ".[pyg]"``, part of ``.[test]``); skipped
without torch_geometric.
"""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

pytest.importorskip("torch_geometric")

from torch_geometric.nn import HeteroConv, MessagePassing  # noqa: E402
from torch_geometric.utils import softmax  # noqa: E402

from hybridnet_rl.policies.graph import (  # noqa: E402
    OBS_KEYS,
    RELATIONS,
    build_graph,
    initial_distances,
    to_heterodata,
)
from hybridnet_rl.policies.hetgat import NEGATIVE_SLOPE, SELF_RELATION, HetGATEncoder  # noqa: E402
from hybridnet_rl.problem.spec import problem_batch  # noqa: E402
from tests.test_hetgat import random_specs  # noqa: E402


class RelationConv(MessagePassing):
    """One relation of one HetGAT layer, per edge, reading the dense layer's parameters."""

    def __init__(self, layer, rel):
        super().__init__(aggr="add", node_dim=0)
        self.layer, self.rel = layer, rel
        self.dst_rel = SELF_RELATION[RELATIONS[rel][1]]

    def forward(self, x, edge_index, edge_attr=None):
        x_src, x_dst = x if isinstance(x, tuple) else (x, x)
        h, o = self.layer.num_heads, self.layer.out_dim
        src = self.layer.fc[self.rel](x_src).view(-1, h, o)
        dst = self.layer.fc[self.dst_rel](x_dst).view(-1, h, o)
        size = (x_src.shape[0], x_dst.shape[0])
        return self.propagate(edge_index, s=src, d=dst, edge_attr=edge_attr, size=size)

    def message(self, s_j, d_i, edge_attr, index, ptr, size_i):
        rel, layer = self.rel, self.layer
        logit = (s_j * layer.attn_src[rel]).sum(-1) + (d_i * layer.attn_dst[rel]).sum(-1)
        msg = s_j
        if edge_attr is not None:
            z = layer.edge_fc[rel](edge_attr).view(s_j.shape)
            logit = logit + (z * layer.attn_edge[rel]).sum(-1)
            msg = s_j + z
        alpha = softmax(F.leaky_relu(logit, NEGATIVE_SLOPE), index, ptr, size_i)
        return alpha.unsqueeze(-1) * msg


def pyg_encoder(encoder, data):
    x = {kind: data[kind].x for kind in data.node_types}
    edge_index = {et: data[et].edge_index for et in data.edge_types}
    edge_attr = {et: data[et].edge_attr for et in data.edge_types if "edge_attr" in data[et]}
    for i, layer in enumerate(encoder.layers):
        conv = HeteroConv(
            {(s, r, d): RelationConv(layer, r) for r, (s, d, _) in RELATIONS.items()}, aggr="sum"
        )
        out = conv(x, edge_index, edge_attr_dict=edge_attr)
        x = {k: v.flatten(1) if layer.concat else v.mean(1) for k, v in out.items()}
        if i < len(encoder.layers) - 1:
            x = {k: torch.relu(v) for k, v in x.items()}
    return x


@pytest.mark.parametrize("heads,seed", [(1, 0), (4, 1), (8, 2)])
def test_dense_hetgat_matches_pyg_heteroconv(heads, seed):
    torch.manual_seed(seed)
    specs = random_specs([3, 7, 5], seed=seed)
    td = problem_batch(specs)
    obs = {k: td[k] for k in OBS_KEYS}
    assigned = torch.full(td["task_mask"].shape, -1)
    assigned[1, :3] = torch.tensor([0, 3, 0])  # a partial schedule in one problem
    graph = build_graph(obs, initial_distances(obs), assigned)
    # random features exercise the attention away from the structured inputs
    graph.x = {k: torch.randn_like(v) * graph.mask[k].unsqueeze(-1) for k, v in graph.x.items()}
    encoder = HetGATEncoder(hidden_dim=16, out_dim=12, num_heads=heads).double()
    graph.x = {k: v.double() for k, v in graph.x.items()}
    graph.edge_attr = {k: v.double() for k, v in graph.edge_attr.items()}
    dense = encoder(graph)
    for b in range(len(specs)):
        ref = pyg_encoder(encoder, to_heterodata(graph, b))
        for kind, h in ref.items():
            got = dense[kind][b][graph.mask[kind][b]]
            torch.testing.assert_close(got, h, atol=1e-5, rtol=1e-5)
        for kind in dense:
            assert (dense[kind][b][~graph.mask[kind][b]] == 0).all()
