#!/bin/sh
# The GPU check in one line: run on a machine with CUDA (CPU-only machines skip its CUDA rows).
cd "$(dirname "$0")/.." && exec python benchmarks/gpu_check.py --out benchmarks/results/gpu_check.md "$@"
