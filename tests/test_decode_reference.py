"""The policies decode bit for bit as they did before the decoding was made faster.

``tests/data/decode_reference.pt`` holds a frozen problem batch and what two shipped checkpoints
(``hybridnet-medium``, ``hetgat-small-batch-mean``) made of it on commit 1003e4f, the last one
before the faster decode loop: the encoder embeddings, sampled (fixed generator seed), greedy,
teacher-forced, chunked and best-of-K decodes, with the deadline-aware mask on (as the
checkpoints were trained) and off, and the gradient of a teacher-forced loss (per parameter its
sum, absolute sum and norm). Everything but the gradient must match exactly: the shipped
checkpoints' results in ``benchmarks/results`` depend on it. The gradient may differ in rounding
(the backward of an equal forward may sum in another order). Run this file as a script to see
how the fixture was recorded; rerecording it is only right when the outputs are meant to change.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from hybridnet_rl.checkpoints import load_policy, resolve_checkpoint
from hybridnet_rl.policies.graph import OBS_KEYS
from hybridnet_rl.problem.spec import ProblemSpec, problem_batch
from tests.conftest import policy_specs

FIXTURE = Path(__file__).parent / "data" / "decode_reference.pt"
CHECKPOINTS = {"hybridnet": "hybridnet-medium", "hetgat": "hetgat-small-batch-mean"}
#: Samples per problem, and rows per chunk of the chunked decode.
K = {"hybridnet": 4, "hetgat": 2}
CHUNK = 7
FIELDS = ("action", "log_prob_agent", "log_prob_task", "entropy")


def reference_batch(name: str):
    """The fixture's problems: padded task and agent counts, deadlines, waits and, in the
    HybridNet batch, a problem with cyclic waits (every task then counts as ready)."""
    if name == "hetgat":
        return problem_batch(policy_specs([9, 6], seed=11))
    cyclic = ProblemSpec(np.full((3, 2), 10.0), waits=np.array([[0, 1, 1], [1, 0, 1]]))
    specs = policy_specs([20, 13, 17], seed=12) + policy_specs([11], seed=13, agents=3)
    return problem_batch([*specs, cyclic])


def _decoded(out) -> dict[str, torch.Tensor]:
    return {f: getattr(out, f) for f in FIELDS}


def outputs(policy, td, k: int) -> dict[str, dict[str, torch.Tensor]]:
    """Every decode the fixture records, for one policy and problem batch."""
    res: dict[str, dict[str, torch.Tensor]] = {}
    with torch.no_grad():
        obs = policy.observe(td)
        enc = policy.encode(obs)
        res["encode"] = dict(enc)
        rows = {key: v.repeat_interleave(k, 0) for key, v in obs.items()}
        rows_enc = {key: v.repeat_interleave(k, 0) for key, v in enc.items()}
        for masked in (True, False):
            policy.deadline_mask = masked
            tag = "masked" if masked else "plain"
            gen = torch.Generator().manual_seed(3)
            sampled = policy.decode(rows, rows_enc, "sample", generator=gen)
            res[f"sample_{tag}"] = _decoded(sampled)
            res[f"greedy_{tag}"] = _decoded(policy.decode(obs, enc, "greedy"))
            res[f"teacher_{tag}"] = _decoded(
                policy.decode(rows, rows_enc, "teacher", action=sampled.action)
            )
            policy.max_rows = CHUNK
            gen = torch.Generator().manual_seed(4)
            res[f"chunked_{tag}"] = _decoded(policy.decode(rows, rows_enc, "sample", generator=gen))
            del policy.max_rows  # back to the class default
            gen = torch.Generator().manual_seed(5)
            best = policy(td.clone(), decode="best_of_k", num_samples=k, generator=gen)
            res[f"best_of_k_{tag}"] = {f: best[f] for f in ("action", "sample_log_prob")}
        policy.deadline_mask = True
    # training: the gradient of a teacher-forced log-likelihood of the masked samples
    policy.zero_grad()
    action = res["sample_masked"]["action"]
    scored = policy.decode(rows, policy.encode(rows), "teacher", action=action)
    scored.log_prob.sum().backward()
    res["grad"] = {
        n: torch.stack([p.grad.sum(), p.grad.abs().sum(), p.grad.norm()])
        for n, p in policy.named_parameters()
    }
    policy.zero_grad()
    return res


def _load_checkpoint(name: str):
    return load_policy(resolve_checkpoint(CHECKPOINTS[name]))


@pytest.fixture(scope="module")
def reference() -> dict:
    return torch.load(FIXTURE, weights_only=True)


@pytest.mark.parametrize("name", sorted(CHECKPOINTS))
def test_decodes_match_the_recorded_reference(reference, name):
    ref = reference[name]
    td = reference_batch(name)
    for key in ref["problem"]:
        assert torch.equal(td[key], ref["problem"][key]), f"the fixture's problem changed: {key}"
    policy = _load_checkpoint(name)
    assert policy.deadline_mask
    got = outputs(policy, td, K[name])
    for part, tensors in ref["outputs"].items():
        for field, want in tensors.items():
            have = got[part][field]
            if part == "grad":
                torch.testing.assert_close(have, want, rtol=1e-4, atol=1e-6, msg=field)
            else:
                assert have.dtype == want.dtype and torch.equal(have, want), f"{part}.{field}"


def record() -> None:
    """Write the fixture (run on the commit whose outputs it is to freeze)."""
    torch.set_num_threads(1)
    data = {}
    for name in CHECKPOINTS:
        td = reference_batch(name)
        data[name] = {
            "problem": {key: td[key] for key in OBS_KEYS},
            "outputs": outputs(_load_checkpoint(name), td, K[name]),
        }
    FIXTURE.parent.mkdir(exist_ok=True)
    torch.save(data, FIXTURE)


if __name__ == "__main__":
    record()
