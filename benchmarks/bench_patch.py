"""Time ``--method patch`` (swatch.methods.patch) and compare nearest-neighbour libraries.

1. :func:`~swatch.methods.patch.patch_transfer` on a synthetic photo of a procedural material
   (ambient input scene, one 256² exemplar cut from the same material): wall and CPU seconds in
   all and per stage, peak RSS, per photo size (``--megapixels``), after a warm-up call.
2. ``--ann``: the search itself on that photo's real patch features — a FAISS inverted file
   (the default index) at several probe counts, FAISS HNSW, and SciPy's k-d tree (exact and
   approximate): seconds per million queries and recall@1 against brute force.

Run: ``python benchmarks/bench_patch.py [--megapixels 0.25 1] [--ann] [--threads N]
[--json FILE]``; ``--quick`` is a smoke run (a 256² photo) whose figures mean nothing.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch
from bench_net import format_facts, machine_facts, peak_rss_mb, quick_defaults, write_json

from swatch.methods.patch import PatchConfig, match_features, patch_transfer
from swatch.render.scenes import render_input
from swatch.synth.procedural import generate


def scene(side: int, seed: int = 3) -> tuple[torch.Tensor, list]:
    """A ``side²`` photo of a procedural material and a 256² exemplar from elsewhere on it."""
    ex = min(256, side // 2)
    m = generate(seed, size=(side, side + ex))
    photo = render_input(m.crop(0, 0, side, side), torch.Generator().manual_seed(seed))
    return photo, [m.crop(0, side, ex, ex).clone()]


def time_transfer(side: int, cfg: PatchConfig) -> dict:
    photo, exemplars = scene(side)
    info: dict = {}
    c0, t0 = time.process_time(), time.perf_counter()
    patch_transfer(photo, exemplars, cfg, info=info)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {
        "side": side,
        "megapixels": side * side / 1e6,
        "wall_s": wall,
        "cpu_s": cpu,
        "stages_s": info["stage_s"],
        "peak_rss_mb": peak_rss_mb(),
        "index": info["index"],
        "indexed_entries": info["indexed_entries"],
    }


def compare_indexes(side: int, cfg: PatchConfig, queries: int, exact: int) -> list[dict]:
    """Each library on the same indexed entries and query pixels; recall@1 on ``exact`` of the
    queries against brute force."""
    import faiss
    from scipy.spatial import cKDTree

    photo, exemplars = scene(side)
    lib, q = match_features(photo, exemplars, cfg)
    g = torch.Generator().manual_seed(0)
    ids = torch.randperm(lib.shape[0], generator=g)[: cfg.library_size]
    data = np.ascontiguousarray(lib[ids].numpy())
    qs = np.ascontiguousarray(q[torch.randperm(q.shape[0], generator=g)[:queries]].numpy())
    ev = min(exact, len(qs))
    truth = torch.cdist(torch.from_numpy(qs[:ev]), torch.from_numpy(data)).argmin(1).numpy()
    rows = []

    def run(name: str, build_s: float, search, n: int | None = None) -> None:
        sub = qs if n is None else qs[:n]
        t0 = time.perf_counter()
        found = search(sub)
        t = time.perf_counter() - t0
        rec = float((found[:ev] == truth[: len(found[:ev])]).mean()) if len(sub) >= ev else None
        rows.append(
            {
                "index": name,
                "build_s": build_s,
                "s_per_million": t / len(sub) * 1e6,
                "recall_at_1": rec,
            }
        )
        print(f"| {name} | {build_s:.1f} | {t / len(sub) * 1e6:.1f} | {fmt_rec(rec)} |", flush=True)

    print(f"\n{len(data)} indexed entries of {data.shape[1]} dimensions, {len(qs)} queries")
    print("\n| index | build s | s per 10⁶ queries | recall@1 |\n|---|---|---|---|")
    d = data.shape[1]
    nlist = int(max(1, min(math.sqrt(len(data)), len(data) // 39)))
    t0 = time.perf_counter()
    ivf = faiss.IndexIVFFlat(faiss.IndexFlatL2(d), d, nlist)
    ivf.cp.seed, ivf.cp.max_points_per_centroid, ivf.cp.niter = 1, 32, 10
    ivf.train(data)
    ivf.add(data)
    build = time.perf_counter() - t0
    for probes in (1, 4, 16):
        ivf.nprobe = probes
        run(f"faiss IVF{nlist} nprobe={probes}", build, lambda x: ivf.search(x, 1)[1][:, 0])

    # The shipped index: cfg.lists·√N lists, cfg.probes probes, cfg.candidates candidates that
    # the method then measures exactly (so recall is of the best of them).
    def reranked(index, k: int):
        def search(x: np.ndarray) -> np.ndarray:
            ids = index.search(x, k)[1]
            d2 = np.square(data[np.maximum(ids, 0)] - x[:, None, :]).sum(-1)
            d2[ids < 0] = np.inf
            return ids[np.arange(len(x)), d2.argmin(1)]

        return search

    shipped = int(max(1, min(cfg.lists * math.sqrt(len(data)), len(data) // 39)))
    t0 = time.perf_counter()
    ivf2 = faiss.IndexIVFFlat(faiss.IndexFlatL2(d), d, shipped)
    ivf2.cp.seed, ivf2.cp.max_points_per_centroid, ivf2.cp.niter = 1, 32, 10
    ivf2.train(data)
    ivf2.add(data)
    build2 = time.perf_counter() - t0
    for index, n, b in ((ivf, nlist, build), (ivf2, shipped, build2)):
        for probes in sorted({2, cfg.probes, 4}):
            index.nprobe = probes
            run(
                f"faiss IVF{n} nprobe={probes}, best of {cfg.candidates}",
                b,
                reranked(index, cfg.candidates),
            )
    t0 = time.perf_counter()
    hnsw = faiss.IndexHNSWFlat(d, 16)
    hnsw.add(data)
    build = time.perf_counter() - t0
    hnsw.hnsw.efSearch = 32
    run("faiss HNSW16 efSearch=32", build, lambda x: hnsw.search(x, 1)[1][:, 0])
    t0 = time.perf_counter()
    tree = cKDTree(data)
    build = time.perf_counter() - t0
    run("scipy cKDTree eps=3", build, lambda x: tree.query(x, k=1, eps=3.0, workers=-1)[1])
    # Exact k-d tree search is slow in this many dimensions: timed on the exact-recall subset.
    run("scipy cKDTree exact", build, lambda x: tree.query(x, k=1, workers=-1)[1], n=ev)
    return rows


def fmt_rec(r: float | None) -> str:
    return "—" if r is None else f"{r:.3f}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--megapixels", type=float, nargs="+", default=[0.25, 1.0])
    p.add_argument("--ann", action="store_true", help="also compare nearest-neighbour libraries")
    p.add_argument("--ann-side", type=int, default=1024, help="photo side for --ann")
    p.add_argument("--queries", type=int, default=100_000, help="queries timed by --ann")
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--json", help="also write the results to this JSON file")
    p.add_argument("--quick", action="store_true", help="smoke run: a 256² photo")
    args = p.parse_args()
    if args.quick:
        quick_defaults(args, megapixels=[0.065], ann_side=256, queries=5000)
    if args.threads:
        torch.set_num_threads(args.threads)
    facts = machine_facts(args.threads)
    print(format_facts(facts))
    print(f"command: {' '.join([Path(sys.executable).name, *sys.argv])}\n")
    cfg = PatchConfig()
    # The first call in a process also pays one-time costs (imports, thread pools, allocator):
    # timed apart on a small photo so the rows below compare sizes, not start-up.
    t0 = time.perf_counter()
    time_transfer(96, cfg)
    warmup = time.perf_counter() - t0
    print(f"warm-up (first call in the process, 96² photo): {warmup:.1f} s\n")
    rows = []
    stages = None
    for mp in args.megapixels:
        side = max(32, round(math.sqrt(mp * 1e6)))
        r = time_transfer(side, cfg)
        rows.append(r)
        if stages is None:
            stages = list(r["stages_s"])
            head = "| photo | MP | wall s | CPU s | " + " | ".join(stages) + " | peak RSS MB |"
            print(head + "\n|" + "---|" * (head.count("|") - 1))
        cells = " | ".join(f"{r['stages_s'][k]:.1f}" for k in stages)
        print(
            f"| {side}² | {r['megapixels']:.2f} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | {cells} "
            f"| {r['peak_rss_mb']:.0f} |",
            flush=True,
        )
    doc = {"facts": facts, "argv": sys.argv, "config": cfg.to_dict(), "warmup_s": warmup}
    doc["rows"] = rows
    if args.ann:
        doc["ann"] = compare_indexes(args.ann_side, cfg, args.queries, exact=1000)
    write_json(args.json, doc)


if __name__ == "__main__":
    main()
