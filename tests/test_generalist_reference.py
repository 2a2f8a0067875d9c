"""The shipped generalist decodes bit for bit as it did before its decode was made faster.

``tests/data/generalist_reference.pt`` holds generated problem batches and what the shipped
``hybridnet`` checkpoint (deadline mask, dynamic and assignment features) made of them on commit
96d1718, before the fused decode step: the encoder embeddings, sampled, greedy, teacher-forced,
chunked and best-of-K decodes with the deadline-aware mask on and off, the gradient of a
teacher-forced loss (per parameter its sum, absolute sum and norm), and one 100-task problem at
K = 16 (the decode benchmark's case). The problems are stored with it, so a change of the
generator does not move them. Every field, the gradient included, must match exactly, with the
compiled step kernels and with their torch fallback. Run this
file as a script to record it; rerecording is only right when the outputs are meant to change.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from hybridnet_rl import step_kernels
from hybridnet_rl.checkpoints import load_policy, resolve_checkpoint
from hybridnet_rl.policies.graph import OBS_KEYS
from hybridnet_rl.problem.generator import get_generator
from tests.test_decode_reference import outputs

FIXTURE = Path(__file__).parent / "data" / "generalist_reference.pt"
CHECKPOINT = "hybridnet"
#: name -> (generator, generator overrides, problems, samples per problem)
BATCHES = {
    "large": ("large", {"num_tasks": (20, 60), "seed": 1}, 3, 4),
    "mix": ("mix", {"seed": 2}, 2, 4),
}
BIG_N, BIG_K = 100, 16


def batch(name: str):
    gen, overrides, count, _ = BATCHES[name]
    return get_generator(gen, **overrides)(count)


def big_problem():
    return get_generator("large", num_tasks=(BIG_N, BIG_N), seed=0)(1)


def big_outputs(policy, td) -> dict[str, dict[str, torch.Tensor]]:
    """The benchmark's case: K samples of one problem, and best-of-K."""
    with torch.no_grad():
        obs = policy.observe(td)
        enc = policy.encode(obs)
        rows = {key: v.repeat_interleave(BIG_K, 0) for key, v in obs.items()}
        rows_enc = {key: v.repeat_interleave(BIG_K, 0) for key, v in enc.items()}
        gen = torch.Generator().manual_seed(0)
        sampled = policy.decode(rows, rows_enc, "sample", generator=gen)
        gen = torch.Generator().manual_seed(1)
        best = policy(td.clone(), decode="best_of_k", num_samples=BIG_K, generator=gen)
    fields = ("action", "log_prob_agent", "log_prob_task", "entropy")
    return {
        "sample": {f: getattr(sampled, f) for f in fields},
        "best_of_k": {f: best[f] for f in ("action", "sample_log_prob")},
    }


def _problem(td) -> TensorDict:
    """The observed keys only: the policy reads nothing else."""
    return TensorDict({key: td[key] for key in OBS_KEYS}, batch_size=td.batch_size)


def _policy():
    policy = load_policy(resolve_checkpoint(CHECKPOINT))
    assert policy.deadline_mask and policy.dynamic_features and policy.assignment_features
    return policy


@pytest.fixture(scope="module")
def reference() -> dict:
    return torch.load(FIXTURE, weights_only=True)


@pytest.fixture(params=["compiled", "torch"])
def kernels(request):
    """Decode with the compiled step kernels, and with their torch fallback."""
    if request.param == "compiled" and step_kernels.numba is None:
        pytest.skip("numba is not installed")
    with step_kernels.torch_only() if request.param == "torch" else contextlib.nullcontext():
        yield request.param


def _stored(ref: dict) -> TensorDict:
    """The recorded problem batch, whatever the generator draws today."""
    problem = ref["problem"]
    return TensorDict(dict(problem), batch_size=problem["task_mask"].shape[:1])


def _check(ref: dict, got: dict) -> None:
    for part, tensors in ref["outputs"].items():
        for field, want in tensors.items():
            have = got[part][field]
            assert have.dtype == want.dtype, f"{part}.{field}"
            assert torch.equal(have, want), f"{part}.{field}"


@pytest.mark.parametrize("name", sorted(BATCHES))
def test_generalist_matches_the_recorded_reference(reference, name, kernels):
    ref = reference[name]
    _check(ref, outputs(_policy(), _stored(ref), BATCHES[name][3]))


def test_generalist_big_problem_matches(reference, kernels):
    ref = reference["big"]
    _check(ref, big_outputs(_policy(), _stored(ref)))


def record() -> None:
    """Write the fixture (run on the commit whose outputs it is to freeze)."""
    torch.set_num_threads(1)
    policy = _policy()
    data = {}
    for name, (*_, k) in BATCHES.items():
        td = batch(name)
        td = _problem(td)
        data[name] = {"problem": td.to_dict(), "outputs": outputs(policy, td, k)}
    td = _problem(big_problem())
    data["big"] = {"problem": td.to_dict(), "outputs": big_outputs(policy, td)}
    FIXTURE.parent.mkdir(exist_ok=True)
    torch.save(data, FIXTURE)


if __name__ == "__main__":
    record()
