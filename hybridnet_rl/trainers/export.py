"""Export a trained policy as a small shippable checkpoint.

``python -m hybridnet_rl.trainers.export runs/<name>/best.pt hybridnet_rl/checkpoints/<name>.pt``

Keeps only the policy keys (name, config, weights) of a policy or training checkpoint, plus its
training config when it has one, and stores
floating-point weights as float16, which halves the file; loading casts them back to the
policy's float32 parameters (the difference is far below what changes a schedule's ranking).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from hybridnet_rl.policies import CHECKPOINT_KEYS, load_checkpoint


def export_checkpoint(source: str | Path, target: str | Path, half: bool = True) -> Path:
    """Write the policy of ``source`` to ``target`` (float16 weights if ``half``)."""
    load_checkpoint(source)  # validates: the policy must rebuild from it
    state = torch.load(source, map_location="cpu", weights_only=True)
    weights = state["state_dict"]
    if half:
        weights = {k: v.half() if v.is_floating_point() else v for k, v in weights.items()}
    out = {key: state[key] for key in CHECKPOINT_KEYS}
    out["state_dict"] = weights
    if "train_config" in state:  # how it was trained (read by the benchmarks)
        out["train_config"] = state["train_config"]
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    torch.save(out, target)
    return target


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path, help="policy or training checkpoint")
    parser.add_argument("target", type=Path, help="output .pt file")
    parser.add_argument("--full-precision", action="store_true", help="keep float32 weights")
    args = parser.parse_args(argv)
    path = export_checkpoint(args.source, args.target, half=not args.full_precision)
    print(f"{path}: {path.stat().st_size / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
