"""Network cost per preset: forward and train-step time and peak RSS.

For every preset (compact, medium, paper) and input size (256, 512) it times one forward pass
(eval mode, no grad) and one train step (forward, the fine-tuning loss, backward, Adam), each
with and without ``torch.compile`` of the loss, and reports the peak resident memory. Every
configuration runs in its own subprocess, so its peak RSS is its own and compile caches do not
carry over between rows. The compact/paper ratios at the end come from the same run.

Run::

    python benchmarks/bench_net.py                      # the full table
    python benchmarks/bench_net.py --quick              # seconds: tiny + compact at 256, eager
    python benchmarks/bench_net.py --presets compact paper --sizes 512 --compile off --reps 5

Times are wall-clock medians (``--reps`` after one warm-up), so run it on an otherwise idle
machine; the header records the machine, the load average and the thread count. This module
also holds the helpers the other benchmark scripts import (run them as scripts, from anywhere).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path

RESULT_TAG = "RESULT "


# ---------------------------------------------------------------------- shared helpers
def cpu_model() -> str:
    """The CPU's marketing name from /proc/cpuinfo (or the platform's guess elsewhere)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_facts(threads: int | None) -> dict:
    """What a reader needs to compare figures: CPU, cores, memory, load, library versions."""
    import torch

    facts = {
        "cpu": cpu_model(),
        "nproc": os.cpu_count(),
        "affinity": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "memory_gb": None,
        "load_avg_1m": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None,
        "python": platform.python_version(),
        "torch": torch.__version__,
        "torch_threads": threads if threads else torch.get_num_threads(),
        "mkldnn": bool(torch.backends.mkldnn.is_available()),
        "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
        "platform": platform.platform(),
        "date": time.strftime("%Y-%m-%d %H:%M"),
    }
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                facts["memory_gb"] = round(int(line.split()[1]) / 2**20, 1)
    except OSError:
        pass
    try:
        import swatch

        facts["swatch"] = getattr(swatch, "__version__", "?")
    except ImportError:
        facts["swatch"] = None
    return facts


def format_facts(facts: dict) -> str:
    cuda = f", GPU {facts['cuda']}" if facts.get("cuda") else ""
    return (
        f"machine: {facts['cpu']}, nproc {facts['nproc']} (affinity {facts['affinity']}), "
        f"{facts['memory_gb']} GB RAM{cuda}; load average {facts['load_avg_1m']} at start\n"
        f"software: python {facts['python']}, torch {facts['torch']} "
        f"(mkldnn {facts['mkldnn']}), swatch {facts['swatch']}, {facts['platform']}\n"
        f"torch threads: {facts['torch_threads']}; date {facts['date']}"
    )


def peak_rss_mb() -> float:
    """This process's peak resident set so far (Linux reports ru_maxrss in KiB)."""
    scale = 1 if sys.platform == "darwin" else 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * scale / 2**20


def thread_env(threads: int | None) -> dict:
    """The environment for a child process: the thread count, and no inherited torch settings."""
    env = dict(os.environ)
    if threads:
        env["OMP_NUM_THREADS"] = env["MKL_NUM_THREADS"] = str(threads)
    return env


def run_measured(cmd: list[str], env: dict, timeout: float) -> dict:
    """Run ``cmd`` to completion; returns its exit code, output, wall time and own peak RSS.

    The child is reaped with ``os.wait4``, which gives *its* resource usage alone (RUSAGE_CHILDREN
    would be the maximum over every child so far).
    """
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, env=env, text=True)
        timer = threading.Timer(timeout, proc.kill)
        timer.start()
        try:
            _, status, usage = os.wait4(proc.pid, 0)
        finally:
            timer.cancel()
        proc.returncode = os.waitstatus_to_exitcode(status)  # already reaped: keep Popen quiet
        wall = time.perf_counter() - t0
        out.seek(0)
        err.seek(0)
        scale = 1 if sys.platform == "darwin" else 1024
        return {
            "returncode": proc.returncode,
            "stdout": out.read(),
            "stderr": err.read(),
            "wall_s": wall,
            "peak_rss_mb": usage.ru_maxrss * scale / 2**20,
            "cpu_s": usage.ru_utime + usage.ru_stime,
        }


def run_worker(script: str, spec: dict, threads: int | None, timeout: float) -> dict:
    """Run ``script --worker SPEC``; returns the worker's RESULT dict (or an ``error`` entry)."""
    res = run_measured(
        [sys.executable, script, "--worker", json.dumps(spec)], thread_env(threads), timeout
    )
    for line in res["stdout"].splitlines():
        if line.startswith(RESULT_TAG):
            return {
                **json.loads(line[len(RESULT_TAG) :]),
                "process_peak_rss_mb": res["peak_rss_mb"],
            }
    tail = (res["stderr"].strip().splitlines() or [f"exit code {res['returncode']}"])[-1]
    return {"error": tail[:200]}


def emit(result: dict) -> None:
    """A worker's answer to its parent: one tagged JSON line on stdout."""
    print(RESULT_TAG + json.dumps(result), flush=True)


def median_time(fn, reps: int, warmup: int = 1) -> tuple[float, list[float]]:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def fmt(value, spec: str = ".3f", missing: str = "—") -> str:
    return missing if value is None else format(value, spec)


def quick_defaults(args: argparse.Namespace, **values) -> None:
    """``--quick``: smaller settings for every option not given on the command line."""
    given = {a.split("=", 1)[0] for a in sys.argv[1:] if a.startswith("--")}
    for name, value in values.items():
        if "--" + name.replace("_", "-") not in given:
            setattr(args, name, value)


def separator(header: str) -> str:
    """The markdown rule under a ``| a | b |`` header."""
    return "|" + "---|" * (header.count("|") - 1)


def write_json(path: str | None, doc: dict) -> None:
    """Write ``doc`` to ``path`` atomically (a temp file next to it, then a rename)."""
    if path:
        target = Path(path)
        tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(doc, indent=2) + "\n")
        os.replace(tmp, target)
        print(f"\nwrote {path}")


# ---------------------------------------------------------------------- worker
def worker(spec: dict) -> dict:
    """Time one (preset, size, compile) configuration in this process."""
    import torch

    from swatch.color import log_encode
    from swatch.maps import Svbrdf
    from swatch.net.unet import PRESETS, SvbrdfUNet
    from swatch.render.scenes import render_input, sample_loss_views
    from swatch.synth.procedural import generate
    from swatch.train.finetune import FinetuneConfig
    from swatch.train.losses import make_loss

    if spec.get("threads"):
        torch.set_num_threads(spec["threads"])
    torch.manual_seed(0)
    size, reps = spec["size"], spec["reps"]
    ft = FinetuneConfig()  # the fine-tuning loss settings: views, SSIM views
    model = SvbrdfUNet(PRESETS[spec["preset"]])
    g = torch.Generator().manual_seed(0)
    target = generate(0, size)
    with torch.no_grad():
        x = log_encode(render_input(target, g))
    views = sample_loss_views(1, g, ft.loss.n_diffuse, ft.loss.n_specular)
    result = {
        **spec,
        "params_m": sum(p.numel() for p in model.parameters()) / 1e6,
        "rss_before_mb": peak_rss_mb(),
    }

    model.eval()
    with torch.no_grad():
        result["forward_s"], _ = median_time(lambda: model(x), reps)
    result["forward_rss_mb"] = peak_rss_mb()

    model.train()
    opt = torch.optim.Adam(model.parameters(), lr=ft.optim.lr, betas=(ft.optim.beta1, 0.999))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        loss_fn = make_loss(spec["compile"])

        def step() -> None:
            pred = Svbrdf.from_network(model(x))
            terms = loss_fn(pred, target, views, True, ft.loss.ssim_views)
            opt.zero_grad(set_to_none=True)
            terms.total.backward()
            opt.step()

        t0 = time.perf_counter()
        step()  # includes the compilation when compile is on
        result["first_step_s"] = time.perf_counter() - t0
        result["train_step_s"], _ = median_time(step, reps, warmup=0)
    result["compile_fell_back"] = any(
        "torch.compile of the loss failed" in str(w.message) for w in caught
    )
    result["train_rss_mb"] = peak_rss_mb()
    return result


# ---------------------------------------------------------------------- report
def ratio_lines(rows: list[dict], a: str, b: str, key: str) -> list[str]:
    out = []
    for r in rows:
        if r.get("preset") != b or r.get(key) is None:
            continue
        ref = next(
            (
                s
                for s in rows
                if s.get("preset") == a
                and s.get("size") == r["size"]
                and s.get("compile") == r["compile"]
                and s.get(key) is not None
            ),
            None,
        )
        if ref is not None:
            out.append(
                f"- {key} at {r['size']}², loss compile {'on' if r['compile'] else 'off'}: "
                f"{b}/{a} = {r[key] / ref[key]:.2f}× ({r[key]:.4g} vs {ref[key]:.4g})"
            )
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--presets", nargs="+", default=["compact", "medium", "paper"])
    p.add_argument("--sizes", type=int, nargs="+", default=[256, 512])
    p.add_argument("--compile", choices=["both", "off", "on"], default="both")
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    p.add_argument("--timeout", type=float, default=3600, help="seconds per configuration")
    p.add_argument("--json", help="also write the results to this JSON file")
    p.add_argument(
        "--quick", action="store_true", help="smoke run: tiny+compact, 256, eager (unless given)"
    )
    p.add_argument("--worker", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.worker:
        emit(worker(json.loads(args.worker)))
        return
    if args.quick:
        quick_defaults(args, presets=["tiny", "compact"], sizes=[256], compile="off", reps=1)
    compiles = {"both": [False, True], "off": [False], "on": [True]}[args.compile]

    facts = machine_facts(args.threads or None)
    print(format_facts(facts))
    print(f"command: {' '.join([Path(sys.executable).name, *sys.argv])}")
    print(f"wall-clock medians of {args.reps} rep(s) after a warm-up; one subprocess per row\n")
    header = (
        "| preset | params | size | loss compile | forward s | forward MP/s | train step s "
        "| first step s | peak RSS fwd MB | peak RSS train MB |"
    )
    print(header)
    print(separator(header))
    rows = []
    for preset in args.presets:
        for size in args.sizes:
            for comp in compiles:
                spec = {
                    "preset": preset,
                    "size": size,
                    "compile": comp,
                    "reps": args.reps,
                    "threads": args.threads or None,
                }
                r = run_worker(__file__, spec, args.threads or None, args.timeout)
                r = {**spec, **r}
                rows.append(r)
                if "error" in r:
                    print(
                        f"| {preset} | | {size} | {'on' if comp else 'off'} | failed: {r['error']} |"
                    )
                    continue
                mps = size * size / 1e6 / r["forward_s"]
                fell = " (fell back to eager)" if r.get("compile_fell_back") else ""
                print(
                    f"| {preset} | {r['params_m']:.2f} M | {size}² | {'on' if comp else 'off'}{fell} "
                    f"| {r['forward_s']:.3f} | {mps:.2f} | {r['train_step_s']:.3f} "
                    f"| {r['first_step_s']:.2f} | {r['forward_rss_mb']:.0f} | {r['train_rss_mb']:.0f} |"
                )
    ref = "compact" if "compact" in args.presets else args.presets[0]
    lines = []
    for other in (p for p in args.presets if p != ref):
        for key in ("forward_s", "train_step_s", "train_rss_mb"):
            lines += ratio_lines(rows, ref, other, key)
    if lines:
        print("\nside by side (same run):")
        print("\n".join(lines))
    write_json(args.json, {"facts": facts, "argv": sys.argv, "rows": rows})


if __name__ == "__main__":
    main()
