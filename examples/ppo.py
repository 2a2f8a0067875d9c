"""Train the HybridNet actor with TorchRL's PPO instead of the built-in REINFORCE trainer.

The HybridNet policy is a torchrl ``ProbabilisticActor`` (``policy.make_actor()``) whose
distribution is over whole schedules, so any TorchRL on-policy objective applies. Here:

* a torchrl ``Collector`` gathers ``rounds``-step episodes (one step = one round) from the
  batched :class:`~hybridnet_rl.envs.MultiRoundSchedulingEnv` (rewards scaled by a
  ``RewardScaling`` transform);
* the critic is a small MLP value head on HybridNet's state embedding (the encoder is shared
  with the actor);
* ``GAE`` computes advantages and ``ClipPPOLoss`` does the clipped update over minibatches from
  a replay buffer.

Usage::

    python examples/ppo.py --scale small --iterations 50 --num-problems 32

It ends with a validation through the library's single evaluation path
(:class:`~hybridnet_rl.trainers.Validator`).
"""

from __future__ import annotations

import argparse

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.data.replay_buffers import SamplerWithoutReplacement
from torchrl.envs import RewardScaling, TransformedEnv
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from hybridnet_rl.envs import MultiRoundSchedulingEnv, RunSettings
from hybridnet_rl.policies import HybridNetPolicy
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.trainers import Validator

#: Rewards are makespans of a few hundred time units; scale them to O(1) for the critic.
REWARD_SCALE = 1e-2


def make_env(generator, num_problems: int, rounds: int = 4, seed: int = 0) -> TransformedEnv:
    """The batched multi-round env with rewards scaled for the critic."""
    settings = RunSettings(rounds=rounds, seed=seed)
    env = MultiRoundSchedulingEnv(generator=generator, batch_size=num_problems, settings=settings)
    return TransformedEnv(env, RewardScaling(loc=0.0, scale=REWARD_SCALE))


def make_actor_critic(policy: HybridNetPolicy, hidden: int = 64):
    """The policy's ``ProbabilisticActor`` and a value head on its state embedding."""
    actor = policy.make_actor()
    encoder = actor.module[0]  # writes the task/agent/state embeddings
    width = 2 * policy.lstm_dim
    head = nn.Sequential(nn.Linear(width, hidden), nn.Tanh(), nn.Linear(hidden, 1))
    value = TensorDictModule(head, in_keys=["state_embedding"], out_keys=["state_value"])
    return actor, TensorDictSequential(encoder, value)


def make_loss(actor, critic, gamma: float = 0.99, lmbda: float = 0.95, clip: float = 0.2):
    """``ClipPPOLoss`` and its ``GAE`` advantage module."""
    loss = ClipPPOLoss(
        actor,
        critic,
        clip_epsilon=clip,
        entropy_coeff=0.0,
        critic_coeff=0.5,
        normalize_advantage=True,
    )
    loss.set_keys(sample_log_prob="sample_log_prob")
    # the encoder writes into index-assigned buffers, which vmap cannot batch
    advantage = GAE(
        gamma=gamma, lmbda=lmbda, value_network=critic, average_gae=False, deactivate_vmap=True
    )
    return loss, advantage


def make_buffer(frames: int, minibatch: int = 32) -> ReplayBuffer:
    """On-policy buffer of one collected batch, sampled without replacement."""
    return ReplayBuffer(
        storage=LazyTensorStorage(frames),
        sampler=SamplerWithoutReplacement(),
        batch_size=min(minibatch, frames),
    )


def ppo_update(
    loss_module: ClipPPOLoss,
    advantage_module: GAE,
    optimizer: torch.optim.Optimizer,
    buffer: ReplayBuffer,
    data,
    epochs: int = 2,
    grad_clip: float = 0.75,
) -> dict[str, float]:
    """PPO epochs over one collected batch ``[B, T]``; returns the mean loss terms."""
    with torch.no_grad():
        advantage_module(data)
    flat = data.reshape(-1)
    buffer.empty()
    buffer.extend(flat)
    totals: dict[str, float] = {}
    count = 0
    for _ in range(epochs):
        for _ in range(max(1, flat.numel() // buffer.batch_size)):
            losses = loss_module(buffer.sample())
            total = losses["loss_objective"] + losses["loss_critic"] + losses["loss_entropy"]
            optimizer.zero_grad(set_to_none=True)
            total.backward()
            torch.nn.utils.clip_grad_norm_(loss_module.parameters(), grad_clip)
            optimizer.step()
            for key in ("loss_objective", "loss_critic"):
                totals[key] = totals.get(key, 0.0) + losses[key].item()
            count += 1
    return {key: value / count for key, value in totals.items()}


def train(
    policy: HybridNetPolicy,
    generator,
    iterations: int = 50,
    num_problems: int = 32,
    rounds: int = 4,
    lr: float = 1e-3,
    seed: int = 0,
    minibatch: int = 32,
    **update_options,
) -> list[dict[str, float]]:
    """Collect ``iterations`` batches of ``num_problems`` episodes and update after each."""
    env = make_env(generator, num_problems, rounds, seed)
    actor, critic = make_actor_critic(policy)
    loss_module, advantage_module = make_loss(actor, critic)
    optimizer = torch.optim.Adam(loss_module.parameters(), lr=lr)
    frames = num_problems * rounds
    buffer = make_buffer(frames, minibatch)
    collector = Collector(
        env,
        actor,
        frames_per_batch=frames,
        total_frames=frames * iterations,
        auto_register_policy_transforms=False,  # no recurrent state: nothing to register
    )
    history = []
    for i, data in enumerate(collector):
        stats = ppo_update(loss_module, advantage_module, optimizer, buffer, data, **update_options)
        stats["reward"] = data["next", "reward"].mean().item() / REWARD_SCALE
        stats["feasibility_pct"] = 100.0 * data["next", "feasible"].float().mean().item()
        history.append(stats)
        collector.update_policy_weights_()
        print(f"iter {i + 1}: " + ", ".join(f"{k} {v:.3f}" for k, v in stats.items()))
    collector.shutdown()
    return history


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scale", default="small", choices=["small", "medium", "large"])
    parser.add_argument("--iterations", type=int, default=50)
    parser.add_argument("--num-problems", type=int, default=32)
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    policy = HybridNetPolicy(num_heads=4, deadline_mask=True)
    train(
        policy,
        get_generator(args.scale, seed=args.seed),
        iterations=args.iterations,
        num_problems=args.num_problems,
        rounds=args.rounds,
        lr=args.lr,
        seed=args.seed,
    )
    validator = Validator(
        get_generator(args.scale, seed=10_000)(64), RunSettings(rounds=args.rounds, seed=0)
    )
    print({k: round(v, 2) for k, v in validator(policy).items()})


if __name__ == "__main__":
    main()
