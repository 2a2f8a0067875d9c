"""examples/ppo.py: HybridNet's actor under torchrl's Collector, GAE and ClipPPOLoss."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import torch
from torchrl.collectors import Collector

from hybridnet_rl.policies import HybridNetPolicy
from hybridnet_rl.problem.generator import get_generator

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "ppo.py"


def load_example():
    spec = importlib.util.spec_from_file_location("ppo_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_one_ppo_update_changes_parameters_with_finite_loss():
    ppo = load_example()
    torch.manual_seed(0)
    policy = HybridNetPolicy(hidden_dim=16, num_heads=2, lstm_dim=8, selector_hidden=16)
    rounds, problems = 2, 3
    env = ppo.make_env(get_generator("small", num_tasks=(4, 5), seed=0), problems, rounds)
    actor, critic = ppo.make_actor_critic(policy, hidden=8)
    loss_module, advantage_module = ppo.make_loss(actor, critic)
    shared = {id(p) for p in critic.parameters()} & {id(p) for p in actor.parameters()}
    assert shared  # the value head sits on the actor's encoder
    optimizer = torch.optim.Adam(loss_module.parameters(), lr=1e-2)
    frames = problems * rounds
    collector = Collector(
        env,
        actor,
        frames_per_batch=frames,
        total_frames=frames,
        auto_register_policy_transforms=False,
    )
    data = next(iter(collector))
    collector.shutdown()
    assert data.batch_size == (problems, rounds)
    assert data["next", "done"][:, -1].all()
    head = critic.module[1]
    policy_before = {k: v.clone() for k, v in policy.state_dict().items()}
    head_before = [p.detach().clone() for p in head.parameters()]
    stats = ppo.ppo_update(
        loss_module, advantage_module, optimizer, ppo.make_buffer(frames, 3), data, epochs=1
    )
    assert all(torch.isfinite(torch.tensor(v)) for v in stats.values()), stats
    changed = [k for k, v in policy.state_dict().items() if not torch.equal(policy_before[k], v)]
    assert any(k.startswith("encoder.") for k in changed)
    assert any(k.startswith("task_selector.") for k in changed)
    assert any(not torch.equal(a, b) for a, b in zip(head_before, head.parameters(), strict=True))
