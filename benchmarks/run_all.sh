#!/usr/bin/env bash
# Benchmarks for docs/benchmarks.md, on an otherwise idle machine (the 2026-12-14 figures there
# came from this script on a 2-core Intel Xeon).
set -u
cd "$(dirname "$0")/.."  # repository root
. .venv/bin/activate
mkdir -p docs/results/bench runs
python benchmarks/bench_transfer.py --megapixels 1 4 --tile-batches 1 4 --json docs/results/bench/transfer.json > runs/bench_transfer.out 2>&1
python benchmarks/bench_memory.py --sizes 1024 2048 4096 8192 --presets compact --json docs/results/bench/memory.json > runs/bench_memory.out 2>&1
python benchmarks/bench_net.py --presets compact paper --sizes 256 512 --compile both --reps 2 --json docs/results/bench/net.json > runs/bench_net.out 2>&1
python benchmarks/bench_finetune.py --presets compact paper --steps 10 --compile both --json docs/results/bench/finetune.json > runs/bench_finetune.out 2>&1
python benchmarks/bench_synth.py --json docs/results/bench/synth.json > runs/bench_synth.out 2>&1
python benchmarks/bench_ops.py --json docs/results/bench/ops.json > runs/bench_ops.out 2>&1
python -m tools.write_benchmarks_doc --force > runs/bench_doc.out 2>&1
echo done > runs/bench.done
