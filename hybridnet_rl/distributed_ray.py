"""Ray as the distributed engine of ``label``, ``solve`` and ``benchmark`` (the ``ray`` extra).

This module owns connecting to a Ray cluster and mapping chunks of problems to its workers
(:func:`map_chunks`). What a chunk's task runs is the local code's own function: a label
chunk's rows (:func:`hybridnet_rl.labels.label_rows`), a run chunk
(:func:`hybridnet_rl.evaluation.solve_chunk`, with the seed the local run gives it). So a run
on Ray writes what the local run writes for the same seeds (up to run times, and up to what a
wall-clock time limit cuts short, which two local runs do not share either).

* :func:`~hybridnet_rl.labels.write_label_set` writes each label chunk as its task finishes: a
  driver that dies loses only the chunks in flight, and the same command continues the set.
* :func:`~hybridnet_rl.evaluation.run_method` puts its chunks back in problem order. A method
  that draws from one random stream across its calls (a policy's sampling, ``random``,
  ``hybridnet-search``; :func:`carries_random_state`) would draw differently when its chunks
  are spread, so it is refused there (:func:`check_spreadable`); the CLI runs such a method in
  its own process and says so (:func:`spread_or_note`).

A task whose worker dies is retried by Ray (:data:`MAX_RETRIES` times). Ray is imported only
when a function here needs it, so the default install never does; nothing of the package is
imported here beyond its errors and :data:`~hybridnet_rl.limits.EVAL_CHUNK` (both import no
torch), so the modules that use this one import it lazily, one way.
"""

from __future__ import annotations

import random
import socket
from collections.abc import Callable, Hashable, Iterator
from typing import Any

from hybridnet_rl.errors import UserError
from hybridnet_rl.limits import EVAL_CHUNK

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
            help="problems per environment, and per Ray task with --ray "
            f"(default {EVAL_CHUNK}); with "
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


# -- mapping chunks to workers ----------------------------------------------------------------


def check_spreadable(method) -> None:
    """Refuse (``ValueError``, one line) a method that :func:`carries_random_state`: spread
    over workers it would draw otherwise than the local run."""
    if carries_random_state(method):
        raise ValueError(
            f"{method.name}: draws from one random stream across problem chunks, so its chunks "
            "cannot be spread over Ray workers with the local run's results; run it without Ray"
        )


def _on_one_thread(fn: Callable, *args):
    """On a worker: ``fn(*args)`` with one torch thread (Ray reserved one CPU for the task)."""
    import torch

    torch.set_num_threads(1)
    return fn(*args)


def map_chunks(
    fn: Callable,
    shared: tuple,
    tasks: dict[Hashable, tuple],
    address: str,
    what: str,
    done: Callable[[Any], None] | None = None,
) -> Iterator[tuple[Hashable, Any]]:
    """``(key, fn(*shared, *tasks[key]))`` for every key of ``tasks``, each a Ray task of one
    CPU on the cluster at ``address``, in the order they finish. ``shared`` is sent to the
    cluster once; ``fn`` must be importable by the workers (a module-level function of the
    package); ``done(result)`` runs as each one comes back (a progress bar); ``what`` names a
    task in the error of one lost after its retries."""
    ray = connect(address)
    remote = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(_on_one_thread)
    refs = [ray.put(value) for value in shared]
    pending = {remote.remote(fn, *refs, *args): key for key, args in tasks.items()}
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
            if done is not None:
                done(value)
            yield key, value
    finally:
        for ref in pending:  # left early (an error, a closed generator)
            ray.cancel(ref, force=True)
