"""Heterogeneous graph attention (HetGAT, Wang et al.), dense and batched over problems.

For every relation ``r = (A -> B)`` and head: project the sources with ``W_r``, score each edge
``e = LeakyReLU(a_r . [W_r x_src || W_self(B) x_dst || z])`` where ``W_self(B)`` is the projection
of ``B``'s own relation (``temporal`` for tasks, ``com`` for agents, ``sin`` for the state) and
``z = W_e,r edge_attr + b_e,r`` the edge embedding (relations with features only), softmax over
each destination's incoming ``r``-edges, and aggregate ``W_r x_src + z``. Relations are summed per
destination type; heads are concatenated or averaged (docs/reference-semantics.md §5.1).

All relations here are complete or bipartite, so each one is a dense ``[B, n_dst, n_src]``
attention with a mask; the edge embedding is linear, so it is never materialized per edge: its
score is ``edge_attr`` times a per-head vector, and its message is the attention-weighted mean of
``edge_attr`` projected once per destination.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from hybridnet_rl.policies.graph import NODE_DIMS, RELATIONS, HetGraph
from hybridnet_rl.policies.products import parameter_products

#: The relation whose projection embeds a destination node of each type in attention scores.
SELF_RELATION: dict[str, str] = {"task": "temporal", "agent": "com", "state": "sin"}
NEGATIVE_SLOPE = 0.2


class HetGATLayer(nn.Module):
    """One multi-head HetGAT layer.

    Args:
        in_dims: input feature size per node type.
        out_dim: output size per head.
        num_heads: attention heads.
        concat: concatenate heads (output ``num_heads * out_dim``) instead of averaging them.
    """

    def __init__(self, in_dims: dict[str, int], out_dim: int, num_heads: int, concat: bool):
        super().__init__()
        self.out_dim, self.num_heads, self.concat = out_dim, num_heads, concat
        width = num_heads * out_dim
        self.fc = nn.ModuleDict(
            {rel: nn.Linear(in_dims[src], width) for rel, (src, _, _) in RELATIONS.items()}
        )
        self.edge_fc = nn.ModuleDict(
            {rel: nn.Linear(e, width) for rel, (_, _, e) in RELATIONS.items() if e}
        )

        def vectors(rels) -> nn.ParameterDict:
            return nn.ParameterDict(
                {rel: nn.Parameter(torch.empty(num_heads, out_dim)) for rel in rels}
            )

        self.attn_src = vectors(RELATIONS)
        self.attn_dst = vectors(RELATIONS)
        self.attn_edge = vectors(self.edge_fc.keys())
        for group in (self.attn_src, self.attn_dst, self.attn_edge):
            for p in group.values():
                nn.init.xavier_normal_(p, gain=nn.init.calculate_gain("relu"))

    @property
    def output_dim(self) -> int:
        return self.num_heads * self.out_dim if self.concat else self.out_dim

    def _fused(self, specs: list[tuple[nn.Linear, torch.Tensor | None]]) -> tuple[Tensor, Tensor]:
        """Weight and bias of one matmul for several projections of the same input (``attn``:
        folded into scores)."""
        h, o = self.num_heads, self.out_dim
        weights, biases = [], []
        for lin, attn in specs:
            if attn is None:
                weights.append(lin.weight)
                biases.append(lin.bias)
            else:  # attn . (W x + b) per head
                weights.append(torch.einsum("ho,hoi->hi", attn, lin.weight.view(h, o, -1)))
                biases.append((lin.bias.view(h, o) * attn).sum(-1))
        return torch.cat(weights), torch.cat(biases)

    def _derived(self) -> dict:
        """The products of the parameters that :meth:`forward` multiplies features with: per
        node type the fused score and projection weights and the score keys they hold, per
        relation with edge features the edge-score vector and bias and the message weight."""
        h, o = self.num_heads, self.out_dim
        attn = {"src": self.attn_src, "dst": self.attn_dst}
        out: dict = {}
        for kind in SELF_RELATION:
            keys = [("src", r) for r, (s, _, _) in RELATIONS.items() if s == kind]
            keys += [("dst", r) for r, (_, d, _) in RELATIONS.items() if d == kind]
            specs = [
                (self.fc[r if side == "src" else SELF_RELATION[kind]], attn[side][r])
                for side, r in keys
            ]
            rels = [r for r, (s, _, _) in RELATIONS.items() if s == kind]
            proj = self._fused([(self.fc[r], None) for r in rels])
            out[kind] = (keys, self._fused(specs), rels, proj)
        for rel, lin in self.edge_fc.items():
            a_e = self.attn_edge[rel]
            w_e, b_e = lin.weight.view(h, o, -1), lin.bias.view(h, o)
            vec = torch.einsum("hoe,ho->he", w_e, a_e)
            # sum_s alpha (W_e e + b_e) = [W_e | b_e] [sum_s alpha e ; sum_s alpha]
            value = torch.cat([w_e, b_e.unsqueeze(-1)], -1).transpose(1, 2)
            out[rel] = (vec, (b_e * a_e).sum(-1), value)
        return out

    def forward(self, x: dict[str, torch.Tensor], graph: HetGraph) -> dict[str, torch.Tensor]:
        """Map node features ``x`` (type -> ``[B, n, in]``) to type -> ``[B, n, output_dim]``."""
        h, o = self.num_heads, self.out_dim
        derived = parameter_products(self, "derived", self._derived)
        scores, proj = {}, {}
        for kind, feats in x.items():
            b, n, _ = feats.shape
            keys, (w, bias), rels, (w_proj, b_proj) = derived[kind]
            fused = F.linear(feats, w, bias).view(b, n, len(keys), h)
            scores.update({key: fused[:, :, i].transpose(1, 2) for i, key in enumerate(keys)})
            fused = F.linear(feats, w_proj, b_proj).view(b, n, len(rels), h, o)
            proj.update({r: fused[:, :, i].transpose(1, 2) for i, r in enumerate(rels)})
        result = {}
        for kind, mask in graph.mask.items():
            alphas, values = [], []
            for rel, (_, dst, _) in RELATIONS.items():
                if dst != kind:
                    continue
                score = scores["src", rel].unsqueeze(-2) + scores["dst", rel].unsqueeze(-1)
                edge = graph.edge_attr.get(rel)  # [B, n_dst, n_src, e]
                if edge is not None:
                    vec, vec_bias, value = derived[rel]
                    score = score + F.linear(edge, vec, vec_bias).permute(0, 3, 1, 2)
                adj = graph.adj[rel].unsqueeze(1)  # [B, 1, n_dst, n_src]
                score = F.leaky_relu(score, NEGATIVE_SLOPE).masked_fill(~adj, float("-inf"))
                alpha = torch.where(adj, torch.softmax(score, dim=-1), 0.0)  # no edge: nothing
                alphas.append(alpha)
                values.append(proj[rel])
                if edge is not None:
                    # the attention-weighted edge mean joins the sources, [W_e | b_e] their values
                    mean_edge = (alpha.unsqueeze(-1) * edge.unsqueeze(1)).sum(-2)
                    alphas.append(torch.cat([mean_edge, alpha.sum(-1, keepdim=True)], -1))
                    values.append(value.unsqueeze(0).expand(alpha.shape[0], -1, -1, -1))
            # every relation into this type in one product: [B, H, n, S] @ [B, H, S, o]
            msg = (torch.cat(alphas, -1) @ torch.cat(values, 2)).transpose(1, 2)  # [B, n, H, o]
            msg = msg.flatten(2) if self.concat else msg.mean(2)
            result[kind] = msg * mask.unsqueeze(-1)
        return result


class HetGATEncoder(nn.Module):
    """Stacked HetGAT layers: heads concatenated in all but the last, averaged in the last.

    Args:
        hidden_dim: per-head size of the hidden layers (paper: 64).
        out_dim: output size per node (64 for HybridNet, split into LSTM ``h, c``).
        num_heads: attention heads (paper: 8; the reference code used 4).
        num_layers: number of layers (paper: 3).
        in_dims: input feature size per node type.
    """

    def __init__(
        self,
        hidden_dim: int = 64,
        out_dim: int = 64,
        num_heads: int = 8,
        num_layers: int = 3,
        in_dims: dict[str, int] | None = None,
    ):
        super().__init__()
        if num_layers < 1:
            raise ValueError(f"num_layers must be >= 1, got {num_layers}")
        dims = dict(in_dims or NODE_DIMS)
        layers = []
        for i in range(num_layers):
            last = i == num_layers - 1
            layer = HetGATLayer(dims, out_dim if last else hidden_dim, num_heads, concat=not last)
            layers.append(layer)
            dims = dict.fromkeys(dims, layer.output_dim)
        self.layers = nn.ModuleList(layers)

    def forward(self, graph: HetGraph) -> dict[str, torch.Tensor]:
        """Node embeddings, type -> ``[B, n, out_dim]`` (zeros on padding)."""
        h = graph.x
        for i, layer in enumerate(self.layers):
            h = layer(h, graph)
            if i < len(self.layers) - 1:
                h = {kind: torch.relu(v) for kind, v in h.items()}
        return h
