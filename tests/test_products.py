"""Parameter products: reused while nothing trains, recomputed after any change to a parameter."""

from __future__ import annotations

import torch
from torch import nn

from hybridnet_rl.policies import get_policy
from hybridnet_rl.policies.products import parameter_products
from hybridnet_rl.problem.spec import problem_batch
from tests.conftest import policy_specs


def test_cached_while_grad_is_off_and_recomputed_after_a_change():
    lin = nn.Linear(3, 2)
    calls = []

    def doubled():
        calls.append(1)
        return lin.weight * 2

    with torch.no_grad():
        first = parameter_products(lin, "doubled", doubled)
        assert parameter_products(lin, "doubled", doubled) is first and len(calls) == 1
        lin.weight.add_(1.0)  # an optimizer step changes the version
        torch.testing.assert_close(parameter_products(lin, "doubled", doubled), lin.weight * 2)
        lin.weight = nn.Parameter(torch.zeros(2, 3))  # a new parameter of the same version
        assert parameter_products(lin, "doubled", doubled).eq(0).all()
    with torch.inference_mode():  # kept apart: inference tensors cannot enter autograd
        assert parameter_products(lin, "doubled", doubled).is_inference() and len(calls) == 4
    with torch.no_grad():
        assert not parameter_products(lin, "doubled", doubled).is_inference() and len(calls) == 5
        assert parameter_products(lin, "other", lambda: lin.bias).shape == (2,)  # its own entry
        assert parameter_products(lin, "doubled", doubled).shape == (2, 3) and len(calls) == 5
    out = parameter_products(lin, "doubled", doubled)  # grad on: fresh, and in the graph
    assert out.requires_grad and len(calls) == 6
    with torch.inference_mode():  # made there: no version to follow, so never kept
        lin = nn.Linear(3, 2)
        first = parameter_products(lin, "doubled", doubled)
        lin.weight.add_(1.0)
        torch.testing.assert_close(parameter_products(lin, "doubled", doubled), lin.weight * 2)
    assert len(calls) == 8


def test_encoder_follows_its_weights_and_still_trains():
    torch.manual_seed(0)
    policy = get_policy("hybridnet", hidden_dim=8, num_heads=2, lstm_dim=4, selector_hidden=8)
    obs = policy.observe(problem_batch(policy_specs([5, 7], seed=1)))
    with torch.no_grad():
        before = policy.encode(obs)["task_embedding"]
        for p in policy.encoder.parameters():
            p.mul_(1.5)
        after = policy.encode(obs)["task_embedding"]
    fresh = get_policy("hybridnet", **policy.config)
    fresh.load_state_dict(policy.state_dict())
    with torch.no_grad():
        assert torch.equal(after, fresh.encode(obs)["task_embedding"])
    assert not torch.equal(before, after)
    for model in (policy, fresh):  # the cached products of policy leave its gradient alone
        sum(e.sum() for e in model.encode(obs).values()).backward()
    grads = [(p.grad, q.grad) for p, q in zip(policy.parameters(), fresh.parameters(), strict=True)]
    assert sum(g is not None for g, _ in grads) > len(grads) // 2
    for g, h in grads:
        assert (g is None and h is None) or torch.equal(g, h)
