"""Checkpoints: names, atomic save/load with a checksum, training state, provenance, export.

Two kinds of file, both plain dicts of tensors and Python values that load with
``torch.load(weights_only=True)``:

* a *policy checkpoint*: :data:`POLICY_KEYS` (policy name, constructor config, weights), the
  ``train_config`` that produced it and ``init`` (the provenance of the checkpoint its weights
  started from) when known;
* a *training checkpoint* (``last.pt``): a policy checkpoint plus the optimizer, lr scheduler and
  baseline states, the step and the RNG state (:data:`TRAINING_KEYS`), so ``--resume``
  continues exactly and ``solve --checkpoint run/last.pt`` works too.

Every file carries ``checksum``: a SHA-256 over everything else in it (tensor bytes, dtypes,
shapes, keys and values), checked on every load, so a file changed after it was written (a
flipped bit) is refused instead of silently changing results. Every write goes to a temporary
file in the same folder, is flushed to disk and then renamed over the target: a kill at any
moment leaves either the previous file or the new one, never a partial file.
"""

from __future__ import annotations

import hashlib
import pickle
import zipfile
from collections.abc import Mapping
from pathlib import Path

import torch

from hybridnet_rl.fileio import write_atomically
from hybridnet_rl.policies import POLICIES, SchedulingPolicy, current_config, get_policy
from hybridnet_rl.policies.hybridnet import ASSIGNMENT_MODULE, DYNAMIC_MODULE, LEARNING_MODULE
from hybridnet_rl.value_rules import POLICY_RULES

#: Checkpoints shipped with the package, loadable by name (``--checkpoint hybridnet-medium``).
CHECKPOINT_DIR = Path(__file__).resolve().parent / "data" / "checkpoints"
POLICY_KEYS: tuple[str, ...] = ("policy", "config", "state_dict", "checksum")
TRAINING_FORMAT = "hybridnet-rl-training"
#: Version 2 added the checksum.
TRAINING_VERSION = 2
TRAINING_KEYS: tuple[str, ...] = (
    *POLICY_KEYS,
    "format",
    "version",
    "step",
    "optimizer",
    "scheduler",
    "baseline",
    "rng",
    "train_config",
)
CHECKSUM_PREFIX = "sha256:"


class CheckpointError(ValueError):
    """A checkpoint is unreadable, altered, malformed, or does not fit the policy it names."""


# -- names --------------------------------------------------------------------------------------


def shipped_checkpoints() -> list[str]:
    """Names of the checkpoints shipped with the package."""
    return sorted(p.stem for p in CHECKPOINT_DIR.glob("*.pt"))


#: Method -> the shipped checkpoint it runs when no ``--checkpoint`` is given: the generalist,
#: trained on 10-110 tasks and teams of 1-4 robots and 2-4 humans. The one table of defaults
#: (a policy without an entry runs untrained weights, with a warning).
METHOD_CHECKPOINTS: dict[str, str] = {
    "hybridnet": "hybridnet",
    "hybridnet-search": "hybridnet",
    "hybridnet-learning": "hybridnet",
}


def default_checkpoint(method: str) -> str | None:
    """The shipped checkpoint that method ``method`` runs by default (``None``: there is none)."""
    name = METHOD_CHECKPOINTS.get(method)
    return name if name is not None and (CHECKPOINT_DIR / f"{name}.pt").is_file() else None


def resolve_checkpoint(checkpoint: str | Path) -> Path:
    """A checkpoint path, or the name of a shipped one (``hybridnet-small`` ...)."""
    path = Path(checkpoint)
    if path.is_file():
        return path
    shipped = CHECKPOINT_DIR / f"{checkpoint}.pt"
    if shipped.is_file():
        return shipped
    raise FileNotFoundError(
        f"no checkpoint file {str(checkpoint)!r} and no shipped one; "
        f"shipped: {shipped_checkpoints()}"
    )


# -- checksum and atomic files ------------------------------------------------------------------


def _feed(digest, value) -> None:
    """Hash ``value`` with its structure, so equal digests mean equal contents."""
    if isinstance(value, torch.Tensor):
        tensor = value.detach().cpu().contiguous()
        digest.update(f"T{tensor.dtype}{tuple(tensor.shape)}".encode())
        digest.update(tensor.reshape(-1).view(torch.uint8).numpy().tobytes())
    elif isinstance(value, Mapping):
        digest.update(f"D{len(value)}".encode())
        for key in sorted(value, key=repr):
            _feed(digest, key)
            _feed(digest, value[key])
    elif isinstance(value, list | tuple):
        digest.update(f"L{type(value).__name__}{len(value)}".encode())
        for item in value:
            _feed(digest, item)
    else:
        digest.update(f"V{type(value).__name__}:{value!r};".encode())


def checksum(state: Mapping) -> str:
    """SHA-256 of every entry of ``state`` but ``checksum`` itself."""
    digest = hashlib.sha256()
    _feed(digest, {k: v for k, v in state.items() if k != "checksum"})
    return CHECKSUM_PREFIX + digest.hexdigest()


def write_checkpoint(state: Mapping, path: str | Path) -> Path:
    """Write ``state`` (plain values and tensors) with its checksum, atomically."""
    state = {k: v for k, v in state.items() if k != "checksum"}
    state["checksum"] = checksum(state)
    return write_atomically(path, lambda handle: torch.save(state, handle))


def read_checkpoint(path: str | Path) -> dict:
    """Load a checkpoint file (``weights_only``) and verify its checksum.

    Raises:
        FileNotFoundError: no file at ``path``.
        CheckpointError: unreadable, without a checksum, or altered since it was written.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint file {str(path)!r}")
    if not zipfile.is_zipfile(path):
        raise CheckpointError(f"{path}: not a checkpoint file (torch checkpoints are zip archives)")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        raise CheckpointError(
            f"{path}: holds objects other than tensors and plain values; refused, since "
            "loading them could run code"
        ) from err
    except Exception as err:
        cause = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise CheckpointError(f"{path}: not a readable checkpoint ({cause})") from err
    if not isinstance(state, dict):
        raise CheckpointError(f"{path}: not a checkpoint (holds a {type(state).__name__})")
    stored = state.get("checksum")
    if stored is None:
        raise CheckpointError(
            f"{path}: has no checksum (written by an older hybridnet-rl, or not by it); "
            "if you trust it, re-save it: python -m hybridnet_rl.trainers.export "
            f"--unverified-source {path} <new.pt>"
        )
    if stored != checksum(state):
        raise CheckpointError(
            f"{path}: checksum mismatch: the file was changed after it was written "
            "(corrupted or tampered); refusing to load it"
        )
    return state


# -- policies -----------------------------------------------------------------------------------


def policy_state(
    policy: SchedulingPolicy, train_config: dict | None = None, init: dict | None = None
) -> dict:
    """The policy-checkpoint entries of ``policy`` (without the checksum)."""
    state = {
        "policy": policy.name,
        "config": dict(policy.config),
        "state_dict": policy.state_dict(),
    }
    if train_config is not None:
        state["train_config"] = train_config
    if init is not None:
        state["init"] = init
    return state


def save_policy(
    policy: SchedulingPolicy,
    path: str | Path,
    train_config: dict | None = None,
    init: dict | None = None,
) -> Path:
    """Write ``policy`` (name, constructor config, weights) to ``path``, atomically.

    Args:
        policy: the policy.
        path: target file.
        train_config: the training config that produced it (``train_config``).
        init: :func:`provenance` of the checkpoint training started from.
    """
    return write_checkpoint(policy_state(policy, train_config, init), path)


def read_policy_state(path: str | Path) -> dict:
    """A verified policy (or training) checkpoint's dict; :class:`CheckpointError` if not one."""
    state = read_checkpoint(path)
    missing = [key for key in POLICY_KEYS if key not in state]
    if missing:
        raise CheckpointError(f"{path}: a policy checkpoint needs the keys {list(POLICY_KEYS)}")
    return state


def load_policy(path: str | Path, policy: str | None = None) -> SchedulingPolicy:
    """Rebuild the policy stored at ``path``: a checkpoint file or the name of a shipped one
    (``load_policy("hybridnet")``, :func:`shipped_checkpoints`; a file of that name wins).

    Args:
        path: checkpoint file or shipped name, resolved by :func:`resolve_checkpoint`.
        policy: the policy name the checkpoint must hold (``hybridnet``, ``hetgat``), if given.

    Returns:
        The policy with its weights, in train mode (``.eval()`` it for rollouts).

    Raises:
        FileNotFoundError: neither a file nor a shipped name.
        CheckpointError: the file is not a valid checkpoint of ``policy``.
    """
    path = resolve_checkpoint(path)
    state = read_policy_state(path)
    name = state["policy"]
    if policy is not None and name != policy:
        raise CheckpointError(f"{path}: holds a {name!r} policy, not {policy!r}")
    if name not in POLICIES:
        raise CheckpointError(f"{path}: unknown policy {name!r}; choose from {sorted(POLICIES)}")
    config = current_config(state["config"])
    check_stored_config(config, path)
    try:
        model = get_policy(name, **config)
    except (TypeError, ValueError) as err:
        raise CheckpointError(f"{path}: config does not fit policy {name!r}: {err}") from err
    _check_shapes(model.state_dict(), state["state_dict"], path)
    try:
        model.load_state_dict(state["state_dict"])
    except RuntimeError as err:
        raise CheckpointError(f"{path}: weights do not fit a {name!r} policy") from err
    return model


def check_stored_config(config: Mapping, path: str | Path) -> None:
    """Check a stored policy config with training's rules (``policy.*`` of the schema) and its
    model size against the memory limit, before anything is built.

    Raises:
        CheckpointError: the first value out of range, or a model too large.
    """
    from hybridnet_rl import limits

    for key, value in config.items():
        rule = POLICY_RULES.get(key)
        cause = rule(value) if rule is not None else None
        if cause is not None:
            raise CheckpointError(f"{path}: stored policy.{key}={value!r}: {cause}")
    need, limit = limits.policy_bytes(config), limits.memory_limit()
    if need > limit:
        raise CheckpointError(
            f"{path}: its policy would need about {limits.human_size(need)} of memory (config "
            f"{dict(config)}), above the limit of {limits.human_size(limit)}"
        )


def _check_shapes(expected: Mapping, stored: Mapping, path: str | Path) -> None:
    """Name the first tensor that is missing, unexpected or of another shape (one line)."""
    for key, tensor in expected.items():
        if key not in stored:
            raise CheckpointError(f"{path}: weights lack tensor {key!r}")
        shape = getattr(stored[key], "shape", None)
        if shape != tensor.shape:
            raise CheckpointError(
                f"{path}: tensor {key!r} has shape {list(shape or [])}, the policy's is "
                f"{list(tensor.shape)}"
            )
    extra = next((key for key in stored if key not in expected), None)
    if extra is not None:
        raise CheckpointError(f"{path}: weights hold an unexpected tensor {extra!r}")


#: Policy options a run may switch on over a checkpoint trained without them, with the module
#: that holds their parameters: those start at zero, so the policy starts as the checkpoint's.
EXTENSIONS: dict[str, str] = {
    "dynamic_features": DYNAMIC_MODULE,
    "assignment_features": ASSIGNMENT_MODULE,
    "learning_features": LEARNING_MODULE,
}


def load_weights_into(
    state: dict,
    policy: SchedulingPolicy,
    source: str,
    ignore: tuple[str, ...] = (),
    extend: bool = False,
) -> None:
    """Load a checkpoint's weights into ``policy`` after checking that they belong to it.

    The saved policy name and constructor config must equal the policy's, except the config
    keys in ``ignore`` (e.g. decoding options when only the weights are reused) and, with
    ``extend``, the :data:`EXTENSIONS` the policy has and the checkpoint lacks: their
    parameters are then the only ones the checkpoint may miss, and they keep their values.

    Raises:
        CheckpointError: on any mismatch.
    """
    if state["policy"] != policy.name:
        raise CheckpointError(f"{source}: holds a {state['policy']!r} policy, not {policy.name!r}")
    saved, current = current_config(state["config"]), dict(policy.config)
    extended = [
        key for key in EXTENSIONS if extend and current.get(key) is True and saved.get(key) is False
    ]
    diff = {
        key: (saved.get(key), current.get(key))
        for key in sorted(set(saved) | set(current))
        if key not in (*ignore, *extended) and saved.get(key) != current.get(key)
    }
    if diff:
        lines = ", ".join(f"{k}: checkpoint {a!r} vs run {b!r}" for k, (a, b) in diff.items())
        raise CheckpointError(f"{source}: policy config does not match the run ({lines})")
    added = {EXTENSIONS[key] for key in extended}  # the modules the checkpoint lacks
    try:
        result = policy.load_state_dict(state["state_dict"], strict=not added)
    except RuntimeError as err:
        raise CheckpointError(f"{source}: weights do not fit the policy: {err}") from err
    if added:
        stray = [k for k in result.missing_keys if k.split(".")[0] not in added]
        if stray or result.unexpected_keys:
            raise CheckpointError(
                f"{source}: weights do not fit the policy (missing {stray}, unexpected "
                f"{result.unexpected_keys})"
            )


# -- training state -----------------------------------------------------------------------------


def save_training_state(path: str | Path, state: Mapping) -> Path:
    """Write a training checkpoint: ``state`` holds all :data:`TRAINING_KEYS` but
    ``format``, ``version`` and ``checksum``."""
    state = {"format": TRAINING_FORMAT, "version": TRAINING_VERSION, **state}
    missing = [key for key in TRAINING_KEYS if key not in state and key != "checksum"]
    if missing:
        raise ValueError(f"training state lacks {missing}")
    return write_checkpoint(state, path)


def load_training_state(path: str | Path) -> dict:
    """Read a verified training checkpoint (``path``: ``last.pt`` or its run folder)."""
    path = Path(path)
    if path.is_dir():
        path = path / "last.pt"
    if not path.is_file():
        raise FileNotFoundError(f"no training checkpoint at {path}")
    state = read_checkpoint(path)
    if state.get("format") != TRAINING_FORMAT:
        raise CheckpointError(
            f"{path}: not a training checkpoint (a policy-only checkpoint cannot be resumed; "
            "use it as trainer.init_checkpoint to start a new run from its weights)"
        )
    if state.get("version") != TRAINING_VERSION:
        raise CheckpointError(
            f"{path}: training checkpoint version {state.get('version')}, this code reads "
            f"version {TRAINING_VERSION}"
        )
    missing = [key for key in TRAINING_KEYS if key not in state]
    if missing:
        raise CheckpointError(f"{path}: training checkpoint lacks {missing}")
    steps = ((state.get("train_config") or {}).get("trainer") or {}).get("steps")
    step = state["step"]
    if not isinstance(step, int) or step < 0 or (isinstance(steps, int) and step > steps):
        raise CheckpointError(
            f"{path}: step {step!r} is not a step of its run (0..{steps} steps); the file is "
            "damaged or was edited"
        )
    check_stored_config(current_config(state["config"]), path)
    return state


# -- provenance and export ----------------------------------------------------------------------


def provenance(state: Mapping, source: str | Path) -> dict:
    """How a checkpoint was trained: where it was read (a shipped checkpoint by its name, so
    that no machine's install path is recorded), its checksum, its training config and
    (recursively) the provenance of the checkpoint its training started from."""
    path = Path(source).resolve()
    shipped = path.parent == CHECKPOINT_DIR and path.suffix == ".pt"
    out = {"checkpoint": path.stem if shipped else str(source), "checksum": state["checksum"]}
    out["train_config"] = state.get("train_config")
    if state.get("init") is not None:
        out["init"] = state["init"]
    return out


def training_baseline(path: str | Path) -> str | None:
    """The baseline name recorded in a checkpoint's training config (``None``: not recorded)."""
    config = read_policy_state(path).get("train_config") or {}
    baseline = (config.get("trainer") or {}).get("baseline")
    return None if baseline is None else str(baseline)


def export_policy(
    source: str | Path, target: str | Path, half: bool = True, verify: bool = True
) -> Path:
    """Write the policy of ``source`` (policy or training checkpoint) to ``target``.

    Keeps the policy, its training config and provenance, drops the training state, and stores
    floating-point weights as float16 if ``half`` (half the file; loading casts them back to
    the policy's float32 parameters, a difference far below what changes a schedule's ranking).

    Args:
        source: the checkpoint to export.
        target: output file (written atomically, with a fresh checksum).
        half: store floating-point weights as float16.
        verify: refuse a source without a checksum. ``False`` only for files written before
            checksums existed, which you trust; a present but wrong checksum is always refused.
    """
    state = _read_for_export(source, verify)
    out = {k: state[k] for k in POLICY_KEYS if k != "checksum"}
    weights = out["state_dict"]
    if half:
        weights = {k: v.half() if v.is_floating_point() else v for k, v in weights.items()}
    out["state_dict"] = weights
    for key in ("train_config", "init"):
        if state.get(key) is not None:
            out[key] = state[key]
    target = Path(target)
    _check_rebuilds(out, source)
    return write_checkpoint(out, target)


def _read_for_export(source: str | Path, verify: bool) -> dict:
    try:
        return read_policy_state(source)
    except CheckpointError as err:
        if verify or "has no checksum" not in str(err):
            raise
    state = torch.load(source, map_location="cpu", weights_only=True)
    missing = [k for k in POLICY_KEYS if k != "checksum" and k not in state]
    if missing:
        raise CheckpointError(f"{source}: a policy checkpoint needs the keys {missing}")
    return state


def _check_rebuilds(state: dict, source: str | Path) -> None:
    name = state["policy"]
    if name not in POLICIES:
        raise CheckpointError(f"{source}: unknown policy {name!r}; choose from {sorted(POLICIES)}")
    try:
        get_policy(name, **current_config(state["config"])).load_state_dict(state["state_dict"])
    except (TypeError, ValueError, RuntimeError) as err:
        raise CheckpointError(f"{source}: the policy does not rebuild from it: {err}") from err
