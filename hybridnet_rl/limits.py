"""Size limits checked before any work: a memory estimate per command, and plain-value bounds.

A command estimates the memory its largest tensors will take from the knobs the user sets
(problem count and size, team, batch, K samples, scenarios, rounds, model size) and refuses in one
line, naming the knob that weighs most, when the estimate exceeds the limit: by default the
machine's physical memory, else ``hybridnet-rl --max-memory SIZE``. The estimates are upper
bounds of the dominant terms (N x N tensors per problem and sample, activations kept for the
gradient, parameters with their optimizer state), not exact accounting.

It also owns the small value checks every command shares: seeds that numpy and torch accept,
thread counts, and names that must stay inside their folder.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping
from typing import TYPE_CHECKING

from hybridnet_rl.errors import UserError

if TYPE_CHECKING:  # limits imports no torch, so --help stays fast
    from hybridnet_rl.problem.base import Generator

#: Largest seed: torch's generators take 64-bit seeds; one bit less keeps numpy and torch equal.
MAX_SEED = 2**63 - 1
#: ``--max-memory`` as set on the command line (``None``: the machine's memory).
_LIMIT: list[int | None] = [None]
_UNITS = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}
#: Bytes per float32 element.
F32 = 4
#: Problems the evaluator holds at once (``run_method``'s default chunk, ``--chunk-size``).
EVAL_CHUNK = 50
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+=-]*")


def parse_size(text: str) -> int:
    """``"8G"``, ``"512M"``, ``"1e9"`` (bytes) as a number of bytes.

    Raises:
        UserError: not a positive, finite size.
    """
    match = re.fullmatch(r"\s*([0-9.eE+]+)\s*([KMGT]?)i?B?\s*", str(text), flags=re.IGNORECASE)
    try:
        value = float(match.group(1)) * _UNITS[match.group(2).upper()] if match else math.nan
    except ValueError:
        value = math.nan
    if not 0 < value < math.inf:
        raise UserError(f"--max-memory {text!r}: wants a positive size such as 8G, 512M or 1e9")
    return int(value)


def set_memory_limit(limit: int | None) -> None:
    """Set the limit of :func:`check_memory` (``None``: the machine's memory)."""
    _LIMIT[0] = limit


def machine_memory() -> int:
    """Physical memory in bytes (a large default where the platform does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 2**40


def memory_limit() -> int:
    return _LIMIT[0] if _LIMIT[0] is not None else machine_memory()


def human_size(size: float) -> str:
    """``size`` bytes as ``1.5 GiB``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if size < 1024 or unit == "PiB":
            return f"{size:.3g} {unit}"
        size /= 1024
    return f"{size:.3g}"  # unreachable


def check_memory(what: str, terms: Mapping[str, float], knobs: Mapping[str, object]) -> None:
    """Refuse when the summed ``terms`` (bytes, keyed by the knob that drives each) exceed the
    memory limit; the message names the heaviest term's knob and its value in ``knobs``.

    Raises:
        UserError: the estimate is above the limit.
    """
    need = sum(terms.values())
    limit = memory_limit()
    if not need > limit:
        return
    heaviest = max(terms, key=terms.get)
    shown = ", ".join(f"{k} {v}" for k, v in knobs.items())
    raise UserError(
        f"{what} would need about {human_size(need)} of memory ({shown}), above the limit of "
        f"{human_size(limit)}; lower {heaviest} (or raise --max-memory)"
    )


def evaluation_terms(
    problems: int,
    tasks: int,
    agents: int,
    samples: int = 1,
    scenarios: int = 0,
    rounds: int = 1,
) -> dict[str, float]:
    """Memory terms of running a method on ``problems`` problems of up to ``tasks`` tasks."""
    nodes = 2 * tasks + 2  # STN: a start and a finish node per task, plus the origin pair
    per_problem = _problem_bytes(tasks, agents)
    chunk = min(problems, EVAL_CHUNK)
    decode = chunk * samples * max(1, scenarios) * nodes * nodes * F32 * 3
    # each run's schedule, times and durations, plus the tensors' overhead per chunk and round
    records = problems * rounds * (tasks * (24 + agents * F32) + 64)
    records += math.ceil(problems / EVAL_CHUNK) * rounds * 3000
    sampled = "--samples/--scenarios" if samples * max(1, scenarios) > 64 else "--tasks"
    return {
        "the problem count": problems * per_problem,
        "--rounds": records,
        "--tasks (problem size)": chunk * per_problem,
        sampled: decode,
    }


def _problem_bytes(tasks: int, agents: int) -> int:
    """Bytes one problem of ``tasks`` tasks and ``agents`` agents holds (its tensors)."""
    return tasks * tasks * 5 + tasks * agents * F32 * 10


def check_evaluation(
    problems: int, tasks: int, agents: int, samples: int = 1, scenarios: int = 0, rounds: int = 1
) -> None:
    """:func:`check_memory` for evaluating ``problems`` problems (solve, benchmark, label)."""
    check_memory(
        "this run",
        evaluation_terms(problems, tasks, agents, samples, scenarios, rounds),
        {
            "problems": problems,
            "tasks": tasks,
            "agents": agents,
            "samples": samples,
            "scenarios": scenarios,
            "rounds": rounds,
        },
    )


def training_terms(config: Mapping) -> tuple[dict[str, float], dict[str, object]]:
    """Memory terms of one training step of a checked, resolved config (plain dicts)."""
    env, policy, trainer = config["env"], config["policy"], config["trainer"]
    tasks, agents = _team(env.get("generator") or {})
    rounds = int(env.get("rounds") or 1)
    batch = int(trainer.get("num_problems") or 1)
    samples = int(trainer.get("num_samples") or 1)
    hidden = int(policy.get("hidden_dim") or 64)
    layers = int(policy.get("num_layers") or 1)
    lstm = int(policy.get("lstm_dim") or 0)
    embed = int(policy.get("embed_dim") or 0)
    heads = int(policy.get("num_heads") or 1)
    width = hidden * layers * max(heads, 1) + lstm + embed
    # parameters, gradients and two Adam moments; activations of every decoding step are kept
    params = 4 * policy_bytes(policy)
    steps = rounds * batch * samples * tasks
    activations = steps * (tasks + agents) * width * F32 * 2
    stn = steps * (2 * tasks + 2) ** 2 * F32 / max(tasks, 1) * 3
    terms = {
        "policy.hidden_dim/num_layers/lstm_dim": params,
        "trainer.num_problems/num_samples or env.rounds": activations + stn,
    }
    knobs = {
        "tasks": tasks,
        "batch": batch,
        "K": samples,
        "rounds": rounds,
        "hidden_dim": hidden,
        "num_layers": layers,
    }
    return terms, knobs


def _team(gen: Mapping) -> tuple[int, int]:
    """Most tasks and agents of a generator node (a preset's, a mixture's ranges or components;
    a value the node leaves out counts as the small preset's)."""
    parts = list(gen.get("components") or []) or [gen]
    tasks = max(most(p.get("num_tasks"), 11) for p in parts)
    agents = max(most(p.get("num_robots"), 2) + most(p.get("num_humans"), 2) for p in parts)
    return tasks, agents


def team_size(generator: Generator) -> tuple[int, int]:
    """Most tasks and most agents (robots + humans) of a problem ``generator`` draws."""
    return most(generator.num_tasks), most(generator.num_robots) + most(generator.num_humans)


def policy_bytes(config: Mapping) -> float:
    """Upper bound of a policy's parameter bytes from its config (width, depth, heads, LSTM)."""
    hidden = int(config.get("hidden_dim") or 64)
    layers = int(config.get("num_layers") or 1)
    lstm = int(config.get("lstm_dim") or 0)
    embed = int(config.get("embed_dim") or 0)
    heads = max(int(config.get("num_heads") or 1), 1)
    selector = int(config.get("selector_hidden") or 0)
    width = hidden * heads + embed + selector
    return F32 * (layers * (width + hidden) ** 2 * 8 + 8 * (lstm + hidden) ** 2 + 4 * width)


def most(value, default: int = 1) -> int:
    """The high end of a count or ``(low, high)`` range (``default`` for ``None``)."""
    if value is None:
        return default
    if isinstance(value, list | tuple):
        return int(max(value)) if value else 1
    return int(value)


def check_training(config: Mapping) -> None:
    """:func:`check_memory` for one training step of ``config`` (after the schema check)."""
    terms, knobs = training_terms(config)
    check_memory("this training run", terms, knobs)
    val = config["trainer"].get("validation") or {}
    check_evaluation(
        int(val.get("num_problems") or 1),
        *_team(config["env"].get("generator") or {}),
        int(val.get("samples") or 1),
        0,
        int(val.get("rounds") or 1),
    )


def check_seed(seed: int, flag: str = "--seed") -> None:
    """Refuse a seed outside ``0..MAX_SEED``."""
    # numpy's generators refuse negative seeds deep inside the run, torch's overflow above 2**64
    if seed < 0:
        raise UserError(f"{flag} {seed}: a seed must be a non-negative integer")
    if seed > MAX_SEED:
        raise UserError(f"{flag} {seed}: a seed must be at most {MAX_SEED} (2**63 - 1)")


def check_threads(threads: int) -> None:
    """Refuse a thread count below 1 or far above the machine's cores."""
    most = 4 * (os.cpu_count() or 1)
    if not 1 <= threads <= most:
        raise UserError(f"--threads {threads}: must be in 1..{most} (4 per core of this machine)")


def name_error(name: object) -> str | None:
    """Why ``name`` cannot name a file or folder inside its folder (``None``: it can)."""
    if name is None:
        return None
    text = str(name)
    if not _NAME.fullmatch(text) or text in (".", ".."):
        return "must be a plain name (letters, digits, . _ + = -), not a path"
    return None


def check_references(cfg) -> None:
    """Check what a training config refers to before the first step: the validation data set
    resolves, and the sizes fit in memory (:func:`check_training`).

    Raises:
        UserError: a reference does not resolve or a size is too large.
    """
    from omegaconf import OmegaConf

    from hybridnet_rl.problem.io import load_data

    config = OmegaConf.to_container(cfg, resolve=True)
    check_training(config)
    data = (config["trainer"].get("validation") or {}).get("data")
    if data:
        try:
            load_data(str(data), limit=1)
        except (FileNotFoundError, ValueError) as err:
            raise UserError(
                f"trainer.validation.data={data}: {' '.join(str(err).split())}"
            ) from None


def check_label_size(num: int, chunk_size: int, tasks: int, agents: int) -> None:
    """:func:`check_memory` for labelling ``num`` problems in chunks of ``chunk_size``."""
    chunk = min(num, chunk_size)
    per_problem = _problem_bytes(tasks, agents)
    terms = {"--num": num * 64.0, "--chunk-size": chunk * per_problem * 3.0}
    knobs = {"problems": num, "chunk size": chunk_size, "tasks": tasks, "agents": agents}
    check_memory("this label run", terms, knobs)
