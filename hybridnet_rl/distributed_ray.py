"""Ray as the distributed engine of ``label``, ``solve`` and ``benchmark`` (the ``ray`` extra).

This module owns connecting to a Ray cluster and mapping chunks of problems to its workers. The
work of a chunk is the local code's own: a label chunk is labelled by
``hybridnet_rl.labels._Labeller`` problem by problem, a run chunk is solved by
:func:`~hybridnet_rl.evaluation.solve_chunk` with the seed the local run gives it. So a run on
Ray writes what the local run writes for the same seeds (up to run times, and up to what a
wall-clock time limit cuts short, which two local runs do not share either).

* :func:`label_chunks` yields each label chunk's rows as its task finishes, and
  :func:`~hybridnet_rl.labels.write_label_set` writes it at once: a driver that dies loses only
  the chunks in flight, and the same command continues the set.
* :func:`run_chunks` solves :func:`~hybridnet_rl.evaluation.run_method`'s chunks on the cluster.
  A method that draws from one random stream across its calls (a policy's sampling, ``random``,
  ``hybridnet-search``; :func:`carries_random_state`) would draw differently when its chunks are
  spread, so it is refused here; the CLI runs such a method in its own process and says so.

A task whose worker dies is retried by Ray (:data:`MAX_RETRIES` times). Ray is imported only
when a function here needs it, so the default install never does.
"""

from __future__ import annotations

import random
import socket
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING, Any

from hybridnet_rl.errors import UserError

if TYPE_CHECKING:
    import numpy as np
    import torch
    from tensordict import TensorDict

    from hybridnet_rl.envs import RunSettings
    from hybridnet_rl.labels import LabelConfig

#: Times Ray reruns a chunk's task whose worker died (the machine went away, out of memory).
MAX_RETRIES = 3
#: What ``--ray`` takes (the CLI's help text).
ADDRESS_HELP = (
    "spread the problems over a Ray cluster: 'auto' (the cluster `ray start` joined this machine "
    "to), 'local' (a Ray instance of its own on this machine), or the head's HOST:PORT"
)
INSTALL_HINT = "pip install 'hybridnet-rl[ray]'"


def add_ray_argument(parser, chunk_size: bool = False) -> None:
    """``--ray ADDRESS`` on a command's ``argparse`` parser; with ``chunk_size``, also
    ``--chunk-size`` of :func:`~hybridnet_rl.evaluation.run_method` (``None``: its default)."""
    parser.add_argument("--ray", metavar="ADDRESS", default=None, help=ADDRESS_HELP)
    if chunk_size:
        parser.add_argument(
            "--chunk-size",
            type=int,
            default=None,
            help="problems per environment, and per Ray task with --ray (default 50); with "
            "stochastic humans, estimator noise or genetic the results depend on it",
        )


class RayError(UserError):
    """Ray missing, unreachable, or a chunk's task lost after its retries (one line)."""


def import_ray():
    """The ``ray`` module, or :class:`RayError` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise RayError(f"--ray needs Ray, the optional extra: {INSTALL_HINT}") from None
    return ray


def connect(address: str):
    """Join the Ray cluster at ``address`` (``auto``, ``local``, ``HOST:PORT``, ``ray://...``)
    unless this process already has Ray initialized (then that one is used as it is); returns
    the ``ray`` module. The connection stays until ``ray.shutdown()`` or the end of the process.
    """
    ray = import_ray()
    if ray.is_initialized():
        return ray
    if not address or not address.strip():
        raise RayError("--ray: give an address (auto, local, HOST:PORT or ray://HOST:PORT)")
    import logging

    if address not in ("local", "auto"):
        _check_reachable(address)
    try:
        # "local" starts an instance of its own even where a cluster runs on this machine
        ray.init(address=address, include_dashboard=False, logging_level=logging.WARNING)
    except (ConnectionError, RuntimeError, ValueError) as err:
        cause = " ".join(str(err).split()) or type(err).__name__
        hint = "; start one with `ray start --head` or use --ray local" if address == "auto" else ""
        raise RayError(f"--ray {address}: cannot connect to Ray ({cause}){hint}") from None
    return ray


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """Fail at once where nothing answers at ``address``: Ray itself retries for minutes."""
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise RayError(f"--ray {address}: not auto, local, HOST:PORT or ray://HOST:PORT")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as err:
        raise RayError(f"--ray {address}: no Ray head answers there ({err})") from None


def carries_random_state(method: Any) -> bool:
    """Whether ``method`` keeps a random generator across calls (its attributes, one level
    down too): its results then depend on what it solved before, so its chunks cannot be
    spread over workers and give the local run's results."""
    import numpy as np
    import torch

    kinds = (torch.Generator, np.random.Generator, np.random.RandomState, random.Random)
    seen = [method, *vars(method).values()] if hasattr(method, "__dict__") else [method]
    for obj in seen:
        values = vars(obj).values() if hasattr(obj, "__dict__") else ()
        if isinstance(obj, kinds) or any(isinstance(v, kinds) for v in values):
            return True
    return False


def spread_or_note(method, name: str, address: str, device) -> str | None:
    """The CLI's choice for ``--ray ADDRESS``: ``address`` (connected) where ``method``'s
    chunks can be spread, else ``None`` after printing why ``name`` runs in this process."""
    import torch

    if torch.device(device).type != "cpu":
        raise RayError(f"--ray: the workers run on their CPUs; not with --device {device}")
    if carries_random_state(method):
        print(
            f"note: --ray: {name} draws from one random stream across problem chunks; it runs "
            "in this process, so that its results are those of a run without --ray"
        )
        return None
    connect(address)
    return address


def _wait_all(ray, refs: dict, what: str) -> Iterator[tuple[Any, Any]]:
    """``(key, result)`` of each task of ``refs`` (``{ref: key}``) as it finishes; on leaving
    early the tasks still pending are cancelled."""
    pending = dict(refs)
    try:
        while pending:
            (ref,), _ = ray.wait(list(pending), num_returns=1)
            key = pending.pop(ref)
            try:
                value = ray.get(ref)
            except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError) as err:
                cause = " ".join(str(err).split())[:200]
                raise RayError(
                    f"--ray: {what} {key} lost after {MAX_RETRIES} retries ({cause}); rerun the "
                    "same command to continue"
                ) from None
            yield key, value
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)


# -- labelling --------------------------------------------------------------------------------


def _label_chunk(config: LabelConfig, indices: list[int]) -> list[dict[str, np.ndarray]]:
    """On a worker: the rows of problems ``indices``, as the local labeller writes them."""
    import torch

    from hybridnet_rl.labels import _Labeller

    torch.set_num_threads(1)  # one CPU per task, as Ray reserved it; CP-SAT runs one worker
    labeller = _Labeller(config)
    return [labeller(index) for index in indices]


def label_chunks(
    config: LabelConfig, chunks: Sequence[int], address: str, bar=None
) -> Iterator[tuple[int, list[dict[str, np.ndarray]]]]:
    """``(chunk, its rows)`` for each of ``chunks``, labelled on the Ray cluster at
    ``address``, in the order they finish (one CPU per chunk task); ``bar`` counts problems."""
    ray = connect(address)
    task = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(_label_chunk)
    config_ref = ray.put(config)
    refs = {task.remote(config_ref, list(config.chunk_indices(c))): c for c in chunks}
    for chunk, rows in _wait_all(ray, refs, "label chunk"):
        if bar is not None:
            bar.update(len(rows))
        yield chunk, rows


# -- solving ----------------------------------------------------------------------------------


def _solve_chunk(method, problems: TensorDict, settings: RunSettings, lo: int, size: int):
    """On a worker: :func:`~hybridnet_rl.evaluation.solve_chunk` on the CPU, one thread."""
    import torch

    from hybridnet_rl.evaluation import solve_chunk

    torch.set_num_threads(1)
    return solve_chunk(method, problems, settings, lo, size, "cpu")


def run_chunks(
    method,
    problems: TensorDict,
    settings: RunSettings,
    starts: Sequence[int],
    chunk_size: int,
    address: str,
    bar=None,
) -> list[dict[str, torch.Tensor]]:
    """:func:`~hybridnet_rl.evaluation.solve_chunk` of each chunk start in ``starts`` on the
    Ray cluster at ``address`` (one CPU per chunk), in the order of ``starts``; ``bar`` counts
    runs (problems x rounds).

    Raises:
        ValueError: ``method`` :func:`carries_random_state` (spread, it would draw otherwise).
    """
    if carries_random_state(method):
        raise ValueError(
            f"{method.name}: draws from one random stream across problem chunks, so its chunks "
            "cannot be spread over Ray workers with the local run's results; run it without Ray"
        )
    ray = connect(address)
    task = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(_solve_chunk)
    method_ref, problems_ref = ray.put(method), ray.put(problems)
    refs = {task.remote(method_ref, problems_ref, settings, lo, chunk_size): lo for lo in starts}
    out = {}
    for lo, chunk in _wait_all(ray, refs, "the chunk of problems from"):
        if bar is not None:
            bar.update(len(chunk["makespan"]) * settings.rounds)
        out[lo] = chunk
    return [out[lo] for lo in starts]
