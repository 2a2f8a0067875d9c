"""Label sets: generated problems with their CP-SAT schedules, stored as tensordict memmaps.

A supervised warm start (``trainer.objective=imitation``) fits schedules that CP-SAT found.
``hybridnet-rl label`` writes them with :func:`write_label_set`; :class:`LabelSet` reads them.

A label set is a folder:

* ``labels.json``: what was labelled (:class:`LabelConfig`: the generator's arguments, seed,
  problem count, CP-SAT time limit, chunk size) and the format version;
* ``chunk_00000/``, ``chunk_00001/``, ...: one :meth:`tensordict.TensorDict.memmap` folder
  per chunk of :attr:`LabelConfig.chunk_size` consecutive problems, written to a temporary
  folder and renamed when complete, so a kill loses at most the chunk in progress and a rerun
  of the same command labels only the chunks that are missing.

Problem ``i`` is drawn alone by the generator reseeded with :func:`problem_seed` ``(seed,
i)``, so every problem is the same whichever chunks were labelled first, by how many workers,
and in which run. Each chunk holds the problem keys of :func:`~hybridnet_rl.problem.spec.
problem_batch` (padded to the generator's largest task count; ``problem_index`` is the global
index ``i``) and :data:`LABEL_KEYS`:

* ``schedule`` ``[C, N, 2]``: CP-SAT's schedule in the canonical order (``-1`` rows where it
  found none), see below;
* ``status`` ``[C]``: the :class:`~hybridnet_rl.outcomes.SolverStatus` (optimal, feasible,
  infeasible: proven that none exists, unknown: none found within the time limit);
* ``optimal`` ``[C]``: proven optimal; ``bound`` ``[C]``: CP-SAT's proven lower bound on the
  makespan (``nan`` where it proved none); ``makespan`` ``[C]``: the evaluator's makespan of
  ``schedule`` (``nan`` without one); ``solve_time`` ``[C]``: CP-SAT's wall seconds (the only
  key that differs between two runs of the same command).

**Canonical order.** A schedule is a set of (task, agent) pairs with each agent's sequence;
many list orders encode it. The labels list it by the earliest (left-justified) start time
of each task under the ``exact`` evaluator, ties broken by finish time, then task id
(:func:`~hybridnet_rl.problem.schedule.earliest_start_order`, the order CP-SAT's solver already
returns). That order keeps every agent's sequence and puts a task after the tasks it waits
on, so the evaluator gives it the times of the left-justified schedule: its makespan is at
most CP-SAT's objective, and equal to it where CP-SAT proved optimality (the tests check
both). CP-SAT's own start times may hold slack; they are not stored.

Labels are computed on the problem as generated: deterministic human durations at zero
repetitions (round 1), planned with ``estimated_durations`` (equal to ``durations`` there),
under the ``exact`` semantics.
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import math
import multiprocessing
import os
import shutil
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict
from tqdm.auto import tqdm

from hybridnet_rl import outcomes
from hybridnet_rl.fileio import LOCK_FILE, lock_folder, write_json
from hybridnet_rl.outcomes import SolverStatus, classify, found_schedule
from hybridnet_rl.problem.generator import ProblemGenerator
from hybridnet_rl.problem.schedule import evaluate_schedule
from hybridnet_rl.solvers.cpsat import CPSATSolver

MANIFEST = "labels.json"
FORMAT = "hybridnet-rl-labels"
VERSION = 1
#: Keys a chunk holds beside the problem keys.
LABEL_KEYS: tuple[str, ...] = ("schedule", "status", "optimal", "bound", "makespan", "solve_time")
#: Spawn key of the problem seeds (a stream of its own, apart from the training steps' seeds).
_LABEL_STREAM = 14
#: The generator arguments a label set records (everything that changes what is drawn).
_GENERATOR_ARGS = tuple(
    name for name in inspect.signature(ProblemGenerator).parameters if name != "seed"
)


class LabelError(ValueError):
    """A label folder that cannot be read or continued (one line: the folder and the cause)."""


def problem_seed(seed: int, index: int) -> int:
    """Seed of labelled problem ``index`` of a set drawn with ``seed`` (32 bits)."""
    sequence = np.random.SeedSequence(int(seed), spawn_key=(_LABEL_STREAM, int(index)))
    return int(sequence.generate_state(1)[0])


@dataclass(frozen=True)
class LabelConfig:
    """What a label set holds; two runs with equal configs write the same problems.

    Attributes:
        generator: the :class:`~hybridnet_rl.problem.generator.ProblemGenerator` arguments (without
            ``seed``), as :func:`generator_arguments` reads them.
        label: the generator's name for run and problem names (``large``, ``n90-110-r4-h4``).
        seed: seed of the problems (problem ``i`` from :func:`problem_seed`).
        num: problems in the set.
        time_limit: CP-SAT's wall-clock seconds per problem (one search worker).
        chunk_size: problems per chunk folder.
    """

    generator: dict
    label: str
    seed: int
    num: int
    time_limit: float
    chunk_size: int

    def __post_init__(self) -> None:
        # as JSON stores it (tuples become lists), so a config read back compares equal
        object.__setattr__(self, "generator", json.loads(json.dumps(self.generator)))

    @property
    def num_chunks(self) -> int:
        return math.ceil(self.num / self.chunk_size)

    def chunk_indices(self, chunk: int) -> range:
        """The problem indices of chunk ``chunk``."""
        return range(chunk * self.chunk_size, min((chunk + 1) * self.chunk_size, self.num))

    def make_generator(self) -> ProblemGenerator:
        return ProblemGenerator(**self.generator)

    def to_dict(self) -> dict:
        return json.loads(json.dumps(dataclasses.asdict(self)))  # tuples as lists, like JSON

    @classmethod
    def of(
        cls,
        generator: ProblemGenerator,
        seed: int,
        num: int,
        time_limit: float,
        chunk_size: int,
    ) -> LabelConfig:
        """The config of labelling ``num`` problems of ``generator`` (its own seed unused)."""
        return cls(
            generator_arguments(generator), generator.label, seed, num, time_limit, chunk_size
        )

    @classmethod
    def from_dict(cls, data: dict) -> LabelConfig:
        return cls(**{f.name: data[f.name] for f in dataclasses.fields(cls)})


def generator_arguments(generator: ProblemGenerator) -> dict:
    """The constructor arguments of ``generator`` (without its seed)."""
    return {name: getattr(generator, name) for name in _GENERATOR_ARGS}


def chunk_name(chunk: int) -> str:
    return f"chunk_{chunk:05d}"


# -- labelling --------------------------------------------------------------------------------


class _Labeller:
    """Draws and solves one problem at a time (in a worker process or in this one)."""

    def __init__(self, config: LabelConfig) -> None:
        self.config = config
        self.generator = config.make_generator()
        self.solver = CPSATSolver(time_limit=config.time_limit, num_workers=1)

    def __call__(self, index: int) -> dict[str, np.ndarray]:
        self.generator.reseed(problem_seed(self.config.seed, index))
        problem = self.generator.batch(self.generator.sample(1))
        problem["problem_index"] = torch.tensor([index])
        out = self.solver(problem.clone())
        status = out["solver_status"]
        schedule = torch.where(found_schedule(status)[:, None, None], out["action"], -1)
        row = {key: value[0] for key, value in problem.items()}
        row.update(
            schedule=schedule[0],
            status=status[0],
            optimal=status[0] == SolverStatus.OPTIMAL,
            bound=out["solver_bound"][0].float(),
            solve_time=out["solve_time"][0].float(),
        )
        # numpy, not tensors: torch would pass tensors between processes through shared memory
        return {key: value.numpy() for key, value in row.items()}


def label_rows(config: LabelConfig, indices: list[int]) -> list[dict[str, np.ndarray]]:
    """The rows of problems ``indices`` of ``config`` (a Ray task's chunk)."""
    return list(map(_Labeller(config), indices))


_WORKER: _Labeller | None = None


def _init_worker(config: LabelConfig) -> None:
    global _WORKER
    torch.set_num_threads(1)
    _WORKER = _Labeller(config)


def _label_in_worker(index: int) -> dict[str, np.ndarray]:
    return _WORKER(index)


def _assemble(rows: list[dict[str, np.ndarray]]) -> TensorDict:
    """One chunk's TensorDict from its problems' rows; adds the evaluator's ``makespan``."""
    keys = rows[0].keys()
    td = TensorDict(
        {key: torch.from_numpy(np.stack([row[key] for row in rows])) for key in keys},
        batch_size=[len(rows)],
    )
    found = found_schedule(td["status"])
    makespan = torch.full((len(rows),), float("nan"))
    if found.any():
        res = evaluate_schedule(td[found], td["schedule"][found], "exact")
        makespan[found] = res["makespan"].float()
    td["makespan"] = makespan
    return td


def _write_chunk(folder: Path, chunk: int, td: TensorDict) -> None:
    tmp = folder / f".{chunk_name(chunk)}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    td.memmap(prefix=str(tmp))
    os.rename(tmp, folder / chunk_name(chunk))  # complete chunks only ever appear whole


def done_chunks(folder: Path, config: LabelConfig) -> list[int]:
    """The chunks of ``config`` already written in ``folder``."""
    return [c for c in range(config.num_chunks) if (folder / chunk_name(c)).is_dir()]


def prepare_folder(folder: Path, config: LabelConfig) -> list[int]:
    """Create ``folder`` for ``config`` or check that it holds the same set; returns the
    chunks still to label.

    Raises:
        LabelError: ``folder`` holds something else (another label set, other files).
    """
    manifest = folder / MANIFEST
    if manifest.is_file():
        stored = read_manifest(folder)
        if stored != config:
            changes = _changes(stored.to_dict(), config.to_dict())
            raise LabelError(
                f"{folder}: holds labels of another command ({'; '.join(changes)}); rerun the "
                "same command to continue it, or label into another folder"
            )
    elif folder.is_dir() and any(p.name != LOCK_FILE for p in folder.iterdir()):
        raise LabelError(f"{folder}: not empty and not a label folder (no {MANIFEST})")
    else:
        payload = {"format": FORMAT, "version": VERSION, **config.to_dict()}
        write_json(manifest, payload)
    for stale in folder.glob(".chunk_*.tmp"):  # left by a run that was killed mid-chunk
        shutil.rmtree(stale, ignore_errors=True)
    done = set(done_chunks(folder, config))
    return [c for c in range(config.num_chunks) if c not in done]


def _changes(old: dict, new: dict, prefix: str = "") -> list[str]:
    out = []
    for key in old:
        if isinstance(old[key], dict):
            out += _changes(old[key], new.get(key, {}), f"{prefix}{key}.")
        elif old[key] != new.get(key):
            out.append(f"{prefix}{key} {old[key]} -> {new.get(key)}")
    return out


def read_manifest(folder: Path) -> LabelConfig:
    """The :class:`LabelConfig` of label folder ``folder``."""
    path = Path(folder) / MANIFEST
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise LabelError(f"{folder}: not a label folder (no {MANIFEST})") from None
    except (OSError, json.JSONDecodeError) as err:
        raise LabelError(f"{path}: unreadable ({err})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise LabelError(f"{path}: not a label manifest")
    if data.get("version") != VERSION:
        raise LabelError(f"{path}: format version {data.get('version')}, this reads {VERSION}")
    try:
        return LabelConfig.from_dict(data)
    except (KeyError, TypeError) as err:
        raise LabelError(f"{path}: malformed manifest ({err})") from None


def write_label_set(
    folder: str | Path,
    config: LabelConfig,
    workers: int = 1,
    progress: bool = False,
    max_chunks: int | None = None,
    ray: str | None = None,
) -> int:
    """Label the problems of ``config`` into ``folder``, continuing what is there.

    Args:
        folder: the label folder (created if missing).
        config: what to label.
        workers: worker processes, each running CP-SAT with one search worker (1: in this
            process).
        progress: show a progress bar (problems).
        max_chunks: stop after writing this many chunks (``None``: all); a partial run that
            the next call continues.
        ray: a Ray address (:func:`hybridnet_rl.distributed_ray.connect`; the ``ray`` extra):
            label the chunks on that cluster instead, one task per chunk, each written as it
            finishes (``workers`` unused).

    Returns:
        The number of chunks written by this call.

    Raises:
        LabelError: ``folder`` holds something other than this label set.
    """
    folder = Path(folder)
    with lock_folder(folder, "label folder"):  # a second labeller is refused, not interleaved
        return _write_label_set(folder, config, workers, progress, max_chunks, ray)


def _write_label_set(
    folder: Path,
    config: LabelConfig,
    workers: int,
    progress: bool,
    max_chunks: int | None,
    ray: str | None,
) -> int:
    missing = prepare_folder(folder, config)
    todo = missing[:max_chunks]
    indices = [i for c in todo for i in config.chunk_indices(c)]
    if not indices:
        return 0
    pool = None
    if workers > 1 and ray is None:
        methods = multiprocessing.get_all_start_methods()
        # fork starts the workers without re-importing torch (before any thread of this one)
        context = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
        pool = context.Pool(workers, initializer=_init_worker, initargs=(config,))
        results: Iterable = pool.imap(_label_in_worker, indices)
    elif ray is None:  # with ray, the cluster's tasks build their own labellers
        results = map(_Labeller(config), indices)
    done = config.num - sum(len(config.chunk_indices(c)) for c in missing)
    bar = tqdm(
        total=config.num,
        initial=done,
        desc=f"label {config.label}",
        unit="problem",
        disable=not progress,
    )
    if ray is not None:
        from hybridnet_rl.distributed_ray import map_chunks  # the optional ray extra

        tasks = {c: (list(config.chunk_indices(c)),) for c in todo}
        labelled = map_chunks(
            label_rows, (config,), tasks, ray, "label chunk", lambda rows: bar.update(len(rows))
        )
    else:
        labelled = _by_chunk(config, todo, results, bar)
    written = 0
    try:
        for chunk, rows in labelled:
            _write_chunk(folder, chunk, _assemble(rows))
            written += 1
    finally:
        bar.close()
        if pool is not None:
            pool.terminate()
            pool.join()
    return written


def _by_chunk(
    config: LabelConfig, chunks: list[int], rows: Iterable, bar
) -> Iterator[tuple[int, list[dict[str, np.ndarray]]]]:
    """``(chunk, its rows)`` for each of ``chunks`` from the problems' rows in index order."""
    out: list[dict[str, np.ndarray]] = []
    position = 0
    for row in rows:
        out.append(row)
        bar.update(1)
        if len(out) == len(config.chunk_indices(chunks[position])):
            yield chunks[position], out
            out, position = [], position + 1


# -- reading ----------------------------------------------------------------------------------


class LabelSet:
    """A complete label folder, read as memory-mapped chunks.

    Args:
        folder: written by :func:`write_label_set` (``hybridnet-rl label``).
        complete: refuse a folder whose labelling has not finished.

    Attributes:
        config: its :class:`LabelConfig`.
        chunks: one memory-mapped TensorDict per chunk (problem keys plus :data:`LABEL_KEYS`).

    Raises:
        LabelError: not a label folder, or (``complete``) chunks are missing.
    """

    def __init__(self, folder: str | Path, complete: bool = True) -> None:
        self.folder = Path(folder)
        self.config = read_manifest(self.folder)
        done = done_chunks(self.folder, self.config)
        if complete and len(done) < self.config.num_chunks:
            raise LabelError(
                f"{self.folder}: incomplete, {len(done)} of {self.config.num_chunks} chunks "
                "labelled; rerun its hybridnet-rl label command to finish it"
            )
        self.chunks: list[TensorDict] = []
        for chunk in done:
            try:
                self.chunks.append(TensorDict.load_memmap(self.folder / chunk_name(chunk)))
            except (OSError, ValueError, KeyError) as err:
                raise LabelError(f"{self.folder / chunk_name(chunk)}: unreadable ({err})") from None
        self._offsets = torch.tensor([0] + [len(c) for c in self.chunks]).cumsum(0)

    def __len__(self) -> int:
        return int(self._offsets[-1])

    def column(self, key: str) -> torch.Tensor:
        """Key ``key`` of every problem, in index order (``status``, ``makespan``...)."""
        return torch.cat([chunk[key] for chunk in self.chunks]).as_subclass(torch.Tensor)

    def found(self) -> torch.Tensor:
        """``[len]`` bool: where CP-SAT found a schedule."""
        return found_schedule(self.column("status"))

    def gather(self, index: torch.Tensor) -> TensorDict:
        """The problems at positions ``index`` (any order, repeats allowed), read from the
        chunks that hold them."""
        index = torch.as_tensor(index, dtype=torch.int64)
        if index.numel() and not (0 <= int(index.min()) and int(index.max()) < len(self)):
            raise IndexError(f"label index out of range 0..{len(self) - 1}")
        if not index.numel():
            return self.chunks[0][:0].to_tensordict()
        chunk = torch.bucketize(index, self._offsets[1:], right=True)
        parts, positions = [], []
        for c in chunk.unique().tolist():
            where = (chunk == c).nonzero().squeeze(1)
            parts.append(self.chunks[c][index[where] - self._offsets[c]].to_tensordict())
            positions.append(where)
        out = torch.cat(parts)
        return out[torch.cat(positions).argsort()]

    def to_tensordict(self) -> TensorDict:
        """Every problem, in memory."""
        return torch.cat([chunk.to_tensordict() for chunk in self.chunks])

    def summary(self) -> dict[str, float]:
        """Problems per outcome (:data:`~hybridnet_rl.outcomes.OUTCOMES`, those that occur; a
        label's schedule counts as feasible), and the mean solve time."""
        status = self.column("status")
        counts = outcomes.count(classify(found_schedule(status), status))
        counts = {name: count for name, count in counts.items() if count}
        return {
            "problems": len(self),
            **counts,
            "mean_solve_time": float(self.column("solve_time").mean()) if len(self) else 0.0,
        }
