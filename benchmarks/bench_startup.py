"""Wall time of a ``swatch`` start: ``--help`` of the root and of the commands an artist runs
first, each in a fresh interpreter (median of ``--reps``), and whether PyTorch was imported.

    python benchmarks/bench_startup.py --reps 5 --json /tmp/startup.json
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

from bench_net import format_facts, machine_facts, write_json

COMMANDS = (["--help"], ["info", "--help"], ["export", "--help"], ["view", "--help"])
# Runs the CLI in-process and reports on stderr whether torch got imported.
_PROBE = (
    "import sys; from swatch.cli import main; sys.argv = ['swatch', *sys.argv[1:]]\n"
    "try:\n    main()\nexcept SystemExit:\n    pass\n"
    "print('TORCH', 'torch' in sys.modules, file=sys.stderr)"
)


def measure(args: list[str], reps: int) -> dict:
    """Median and all wall times of ``swatch ARGS`` in fresh interpreters."""
    times, torch_loaded = [], False
    for _ in range(reps):
        start = time.perf_counter()
        done = subprocess.run(
            [sys.executable, "-c", _PROBE, *args], capture_output=True, text=True, check=True
        )
        times.append(time.perf_counter() - start)
        torch_loaded |= "TORCH True" in done.stderr
    return {
        "command": " ".join(args),
        "median_s": statistics.median(times),
        "times_s": times,
        "torch_imported": torch_loaded,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--reps", type=int, default=5)
    p.add_argument("--json", default=None)
    args = p.parse_args()
    facts = machine_facts(None)
    print(format_facts(facts))
    rows = [measure(list(c), args.reps) for c in COMMANDS]
    print("\n| command | median s | torch imported |\n|---|---|---|")
    for r in rows:
        print(f"| swatch {r['command']} | {r['median_s']:.2f} | {r['torch_imported']} |")
    write_json(args.json, {"machine": facts, "rows": rows})


if __name__ == "__main__":
    main()
