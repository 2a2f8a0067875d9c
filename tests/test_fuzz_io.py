"""Property-based fuzzing of the reference-format loader (hypothesis, bounded examples).

Random bytes, random tokens and random values go through
:func:`hybridnet_rl.problem.io.parse_problem`.
Only :class:`~hybridnet_rl.problem.io.ReferenceFormatError` may escape, as one line naming a file
of the
problem; every problem it accepts must evaluate without error under both semantics, in every
round, and exactly: the float32 evaluation equals a float64 evaluation of the same problem.
"""

from __future__ import annotations

import numpy as np
import torch
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from hybridnet_rl.constants import SEMANTICS
from hybridnet_rl.problem.humans import expected_durations
from hybridnet_rl.problem.io import ReferenceFormatError, parse_problem
from hybridnet_rl.problem.schedule import evaluate_schedule
from hybridnet_rl.problem.spec import ProblemSpec, problem_batch

STEM = "fuzz/problem_0001"
SUFFIXES = ("", "_dur", "_ddl", "_wait", "_human")
#: float32 holds every integer up to 2**(significand bits + 1) exactly, and no further.
F32_EXACT = 2 ** (np.finfo(np.float32).nmant + 1)
FUZZ = settings(
    max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)

#: A valid problem (2 tasks, 1 robot, 1 human) that the strategies below mutate.
BASE = {
    "": b"2 1 1 5 15 100 0.25 0.25\n",
    "_dur": b"10 20\n30 15\n",
    "_ddl": b"2 60\n",
    "_wait": b"2 1 3\n",
    "_human": b"15 2 5 1 0.5 0.1\n10 1 5 1 0.5 0.1\n",
}

TOKENS = [
    *("0", "1", "2", "3", "5", "10", "60", "-1", "-20", "0.5", "1.0", "+3", ".5", "1e1", "7e0"),
    *("16777216", "16777217", "8388608", "1e12", "1e20", "1e999", "-1e999", "9" * 30),
    *("nan", "NaN", "inf", "-inf", "Infinity", "1_0", "0x10", "x", "\x00", "é", "٣", "1,5"),
]


def _parse(files: dict[str, bytes]) -> ProblemSpec | None:
    """The accepted problem, or ``None`` after checking the refusal is one line naming a file."""
    try:
        spec = parse_problem(STEM, lambda path: files.get(path.removeprefix(STEM)[:-4]))
        event("accepted")
        return spec
    except ReferenceFormatError as err:
        event("refused")
        message = str(err)
        assert "\n" not in message
        assert any(message.startswith(f"{STEM}{suffix}.txt") for suffix in SUFFIXES), message
        return None


def _exact_batch(spec: ProblemSpec):
    """The problem's batch in float64 straight from the spec's values (no float32 rounding)."""
    td = problem_batch([spec]).apply(lambda x: x.double() if x.is_floating_point() else x)
    n, m = spec.num_tasks, spec.num_agents
    td["file_durations"][0, :n, :m] = torch.from_numpy(spec.file_durations)
    td["deadline"][0, :n] = torch.from_numpy(spec.deadline)
    td["horizon"][0] = spec.horizon
    for i, j, w in spec.waits:
        td["wait"][0, int(i), int(j)] = w
    return td


def _check_evaluates_exactly(spec: ProblemSpec) -> None:
    td = problem_batch([spec])
    exact = _exact_batch(spec)
    n, m = spec.num_tasks, spec.num_agents
    assert torch.equal(td["durations"][0, :n, :m].double(), torch.from_numpy(spec.durations))
    action = torch.tensor([[[i, i % m] for i in range(n)]])
    for done in (0, 1, 2, 3, 10, 1000):  # repetitions of every pair: any round of any episode
        reps = torch.full_like(td["repetitions"], done)
        durations = expected_durations(td, reps)  # float32, as the environment computes them
        real = durations[0, :n, :m]
        assert bool(((real >= 1) & (real <= F32_EXACT)).all()), real
        assert bool((real == real.trunc()).all())
        for semantics in SEMANTICS:
            got = evaluate_schedule(td, action, semantics, durations=durations)
            ref = evaluate_schedule(exact, action, semantics, durations=durations.double())
            assert torch.equal(got["feasible"], ref["feasible"])
            assert torch.equal(got["num_executed"], ref["num_executed"])
            assert float(got["makespan"][0]) == float(ref["makespan"][0])
            assert 0 <= float(got["makespan"][0]) <= F32_EXACT


def test_base_problem_is_accepted():
    spec = parse_problem(STEM, lambda path: BASE.get(path.removeprefix(STEM)[:-4]))
    assert spec.num_tasks == 2 and spec.deadline[1] == 60 and spec.durations[0, 1] == 20
    _check_evaluates_exactly(spec)


@FUZZ
@given(suffix=st.sampled_from(SUFFIXES), data=st.binary(max_size=80))
def test_random_bytes_in_one_file(suffix, data):
    spec = _parse({**BASE, suffix: data})
    if spec is not None:
        _check_evaluates_exactly(spec)


_line = st.lists(st.sampled_from(TOKENS), min_size=0, max_size=13).map(" ".join)
_text = st.lists(_line, min_size=0, max_size=4).map(lambda lines: "\n".join(lines) + "\n")


@FUZZ
@given(suffix=st.sampled_from(SUFFIXES), text=_text)
def test_random_tokens_in_one_file(suffix, text):
    spec = _parse({**BASE, suffix: text.encode()})
    if spec is not None:
        _check_evaluates_exactly(spec)


# A problem of valid values, then up to two values replaced by edge ones: many drawn problems are
# accepted and evaluated, and every kind of refusal is still reached.
_EDGES = [
    *(0, -1, -20, 2**23, 2**24 - 1, 2**24, 2**24 + 1, 10**12, 10**20),
    *(0.5, 10.25, -0.5, 1e30, float("inf"), float("-inf"), float("nan")),
]
_small = st.integers(1, 40)
# The _dur.txt matrix is scaled up now and then, so that times near and past 2**24 (each value, or
# only their sum along a path) are drawn too.
_scale = st.sampled_from([1, 1, 1, 1, 2**17, 2**18, 2**19, 2**20])
_spread = st.integers(0, 30).map(lambda v: v / 10)  # standard deviations and beta
# The learning curve's c and k: mostly valid, c <= 0 (durations that turn non-positive in a later
# round) and negative k (humans who slow down) in about one cell of six.
_c = st.one_of(*[_small] * 5, st.integers(-20, 0))
_k = st.one_of(*[_small] * 5, st.integers(-20, 0))


def _rows(rows) -> bytes:
    return "".join(
        " ".join(repr(v) if isinstance(v, float) else str(v) for v in r) + "\n" for r in rows
    ).encode()


@st.composite
def _problems(draw) -> dict[str, bytes]:
    """Well-shaped files (right widths and row counts) holding random values."""
    n = draw(st.integers(1, 5))
    r, h = draw(st.sampled_from([(1, 0), (0, 1), (1, 1), (2, 1)]))
    tasks = st.integers(1, n)
    rows = {
        "_dur": (
            np.array(
                draw(
                    st.lists(
                        st.lists(_small, min_size=r + h, max_size=r + h), min_size=n, max_size=n
                    )
                )
            )
            * draw(_scale)
        ).tolist(),
        "_ddl": draw(st.lists(st.tuples(tasks, _small).map(list), max_size=3)),
        "_wait": draw(st.lists(st.tuples(tasks, tasks, st.integers(0, 10)).map(list), max_size=4)),
        "_human": [
            sum(
                draw(
                    st.lists(
                        st.tuples(_c, _spread, _k, _spread, _spread, _spread),
                        min_size=h,
                        max_size=h,
                    )
                ),
                (),
            )
            for _ in range(n)
        ],
    }
    rows["_human"] = [list(row) for row in rows["_human"]]
    edits = st.tuples(st.sampled_from(list(rows)), st.integers(0, 4), st.integers(0, 11))
    for (key, row, col), value in draw(
        st.lists(st.tuples(edits, st.sampled_from(_EDGES)), max_size=2)
    ):
        if row < len(rows[key]) and col < len(rows[key][row]):
            rows[key][row][col] = value
    return {"": _rows([[n, r, h, 5, 15, 100, 0.25, 0.25]])} | {k: _rows(v) for k, v in rows.items()}


@FUZZ
@given(files=_problems())
def test_random_values_in_well_shaped_files(files):
    spec = _parse(files)
    if spec is not None:
        _check_evaluates_exactly(spec)


@settings(max_examples=30, deadline=None, derandomize=True)
@given(files=_problems())
def test_accepted_problems_round_trip(files, tmp_path_factory):
    """What the loader accepts, the writer writes back to files that load to the same problem."""
    from hybridnet_rl.problem.io import read_problem, write_problem

    spec = _parse(files)
    if spec is None:
        return
    folder = tmp_path_factory.mktemp("round_trip")
    again = read_problem(write_problem(spec, folder, 1))
    for key in ("durations", "file_durations", "deadline", "waits"):
        np.testing.assert_array_equal(getattr(spec, key), getattr(again, key))
