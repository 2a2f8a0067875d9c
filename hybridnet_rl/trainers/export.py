"""Export a trained policy as a small shippable checkpoint.

``python -m hybridnet_rl.trainers.export runs/<name>/best.pt <name>.pt`` (shipped ones live in
``hybridnet_rl/data/checkpoints/``).

The command line of :func:`hybridnet_rl.checkpoints.export_policy`: keeps the policy, how it was
trained and its provenance, with float16 weights (half the file) unless ``--full-precision``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hybridnet_rl.checkpoints import CheckpointError, export_policy


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path, help="policy or training checkpoint")
    parser.add_argument("target", type=Path, help="output .pt file")
    parser.add_argument("--full-precision", action="store_true", help="keep float32 weights")
    parser.add_argument(
        "--unverified-source",
        action="store_true",
        help="accept a source that has no checksum (written before checksums existed); "
        "a source whose checksum is wrong is still refused",
    )
    args = parser.parse_args(argv)
    try:
        half, verify = not args.full_precision, not args.unverified_source
        path = export_policy(args.source, args.target, half=half, verify=verify)
    except (CheckpointError, FileNotFoundError) as err:
        print(f"export: error: {err}", file=sys.stderr)
        return 2
    print(f"{path}: {path.stat().st_size / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
