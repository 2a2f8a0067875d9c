import pytest
import torch

from hybridnet_rl.constants import ESTIMATOR_STD0, MAX_DURATION, MIN_DURATION
from hybridnet_rl.problem.generator import ProblemGenerator
from hybridnet_rl.problem.humans import (
    estimate_durations,
    estimator_std,
    expected_durations,
    human_cells,
    learning_curve,
    sample_durations,
)


@pytest.fixture(scope="module")
def td():
    return ProblemGenerator(num_tasks=(9, 11), learning="gradual", seed=0)(64)


def test_learning_curve_values():
    out = learning_curve(
        torch.tensor([51.0, 30.0]),
        torch.tensor([3.0, 20.0]),
        torch.tensor([10.0, 0.5]),
        torch.tensor([0, 2]),
    )
    assert out.tolist() == [54.0, float(int(30 + 20 * torch.exp(torch.tensor(-1.0))))]


def test_expected_durations_follow_curve(td):
    cells = human_cells(td)
    assert torch.equal(expected_durations(td), td["durations"])  # n = 0: c + k
    later = expected_durations(td, torch.full_like(td["repetitions"], 3))
    assert (later[cells] < td["durations"][cells]).all()
    assert torch.equal(later[~cells], td["durations"][~cells])


@pytest.mark.parametrize("reps", [0, 2])
def test_stochastic_draws_clipped_and_seeded(td, reps):
    wide = td.clone()
    wide["lc_c_std"] = wide["lc_c_std"] * 20  # make out-of-range draws common
    wide["lc_k_std"] = wide["lc_k_std"] * 20
    rep = torch.full_like(td["repetitions"], reps)
    draw = sample_durations(wide, rep, torch.Generator().manual_seed(1))
    cells = human_cells(td)
    assert draw[cells].min() == MIN_DURATION and draw[cells].max() == MAX_DURATION
    assert torch.equal(draw[~cells], td["durations"][~cells])
    again = sample_durations(wide, rep, torch.Generator().manual_seed(1))
    assert torch.equal(draw, again)
    other = sample_durations(wide, rep, torch.Generator().manual_seed(2))
    assert not torch.equal(draw, other)
    raw = sample_durations(wide, rep, torch.Generator().manual_seed(1), clip=None)
    assert raw[cells].min() >= 1 and raw[cells].max() > MAX_DURATION


def test_stochastic_draws_centred(td):
    g = torch.Generator().manual_seed(0)
    draws = torch.stack([sample_durations(td, generator=g) for _ in range(200)])
    cells = human_cells(td)
    mean_err = (draws.mean(0) - td["durations"])[cells]
    # Clipping and truncation bias the mean slightly; the spread (std <= 27) averages out.
    assert mean_err.abs().mean() < 3.0
    assert draws.std(0)[cells].mean() > 1.0


def test_estimator_std_shrinks():
    std = estimator_std(torch.arange(5))
    assert std[0] == ESTIMATOR_STD0
    assert (std[1:] < std[:-1]).all()
    torch.testing.assert_close(std[2], ESTIMATOR_STD0 * torch.exp(torch.tensor(-1.0)))


def test_estimator_noise_and_exactness(td):
    cells = human_cells(td)
    assert torch.equal(estimate_durations(td, noise=False), td["durations"])
    g = torch.Generator().manual_seed(0)
    errs = []
    for n in (0, 4):
        rep = torch.full_like(td["repetitions"], n)
        est = estimate_durations(td, repetitions=rep, generator=g)
        assert torch.equal(est[~cells], td["durations"][~cells])  # robots exact
        assert (est[cells] >= 1).all() and torch.equal(est, est.trunc())
        errs.append((est - td["durations"])[cells].std())
    assert 12 < errs[0] < 18  # std 15
    assert errs[1] < 3  # std 15 * exp(-2) ~ 2.0
