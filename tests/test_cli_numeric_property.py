"""Property: any value of any numeric flag ends in a result (exit 0) or in one line with exit 2,
never a traceback. A small ``--max-memory`` keeps the legal values' runs short."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hybridnet_rl import limits
from hybridnet_rl.cli import main

FLAGS = [
    "--samples",
    "--scenarios",
    "--scenario-scale",
    "--rounds",
    "--seed",
    "--limit",
    "--time-limit",
    "--workers",
    "--threads",
    "--tasks",
    "--robots",
    "--humans",
]
NUMBERS = st.one_of(
    st.integers(min_value=-(2**70), max_value=2**70),
    st.integers(min_value=-3, max_value=40),
    st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=False),
    st.sampled_from(["1e9", "inf", "-inf", "nan", "", " ", "0x10", "1_000", "3:2", "2:", "-0"]),
).map(lambda v: v if isinstance(v, str) else repr(v) if isinstance(v, float) else str(v))


@pytest.fixture(autouse=True)
def _reset_limit():
    yield
    limits.set_memory_limit(None)


def run(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as done:
        return done.code


@settings(
    max_examples=20,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
    derandomize=True,
)
@given(flag=st.sampled_from(FLAGS), value=NUMBERS, method=st.sampled_from(["edf", "hybridnet"]))
def test_numeric_flags_end_in_a_result_or_one_line(tmp_path, capsys, flag, value, method):
    out = tmp_path / "r.json"
    base = ["solve", "--method", method, "--generate", "small:1", "--out", str(out)]
    flags = [f"{flag}={value}"]
    argv = (
        ["--max-memory", "2M", *flags, *base]
        if flag == "--threads"
        else ["--max-memory", "2M", *base, *flags]
    )
    # one round (reference semantics) and K = 2 unless the flag under test sets them
    argv += ["--no-progress", "--semantics", "reference"]
    argv += ["--samples", "2"] if flag != "--samples" else []
    capsys.readouterr()
    status = run(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip() and "Warning" not in line]
    assert "Traceback" not in err
    if status == 0:
        assert out.is_file()
    else:
        assert status == 2, err
        errors = [line for line in lines if "error:" in line]
        assert len(errors) == 1, err
    if flag in ("--scenario-scale", "--time-limit") and status == 0:
        assert math.isfinite(float(value)) and float(value) > 0
