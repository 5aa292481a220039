"""The runner of docs/results.md: run the missing sections, then rebuild the page.

Every table, figure and number of the page comes from here (the page itself from
:mod:`tools.results.formatters`, the sections from :mod:`tools.results.sections`):

    python -m tools.make_results                   # run every missing section, then the page
    python -m tools.make_results --only quality    # one section (several: quality,long)
    python -m tools.make_results --rerun quality   # run it again although its output exists
    python -m tools.make_results --only markdown   # just rebuild docs/results.md
    python -m tools.make_results --dry-run         # list sections, commands, cached or not
    python -m tools.make_results --quick --out /tmp/r --threads 1   # minutes-long smoke run
    python -m tools.make_results --jobs 4          # 4 worker processes per swatch evaluate

Sections (each writes under ``--out``, default docs/results, and is *cached*: a section whose
output exists is not run again unless named in ``--rerun``, so they can be run one at a time,
over several days if need be; the page is rebuilt from whatever exists after every call):

* ``quality``: ``swatch evaluate`` on six real materials, 1024-px photos, pretrained / ours /
  random_init / mean / lookup, convergence curves of both inits (also the prior-vs-random table);
* ``long``: ours on two materials up to 1000 fine-tune steps (the paper's setting);
* ``ablation``: no_augment vs ours with K = 2 ground-truth exemplars;
* ``mixed``: the unseen ``mixed`` lighting (area lights, sky, illumination gradient);
* ``raking``: a photo lighting that no network saw (``swatch.eval.lightings``: a grazing warm
  lamp and a weak sky), with the patch method beside the others and a per-material table;
* ``overcast`` and ``soft``: two more lightings no network saw: a tilted overcast sky alone;
  five soft coloured lamps (2700–6500 K), a sky and a gradient across the wall;
* ``capture``: exemplars from the flash network on simulated flash photos (paper's "Ours w/
  D18 exemplar");
* ``procedural``: four procedural materials from a seed range that neither pre-training nor its
  validation draws (``swatch synth``), evaluated like ``quality`` at 512 px;
* ``prior``: both priors against trivial predictors (``python -m tools.prior_report``);
* ``exposure``: ``examples/exposure_check.py`` (``--exposure auto`` at −1, 0, +1 EV);
* ``regions``: ``examples/regions_check.py scene`` (a wall of one colour and two reflectances,
  transferred without and with ``--regions``);
* ``markdown``: only the page (no computation).

Every ``swatch evaluate`` runs its materials in ``--jobs`` worker processes (default 2, one
thread each). The job count changes wall times only, so a section recorded with another one is
not reported as made by another command.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from swatch.outputs import write_bytes
from tools.results.formatters import write_markdown
from tools.results.sections import (
    ROOT,
    SECTIONS,
    Section,
    Settings,
    build_sections,
    record_path,
    rel,
    show,
)


def run(cmd: list[str], threads: int | None) -> None:
    argv = list(cmd)
    if argv[0] == "swatch":
        argv = [sys.executable, "-m", "swatch.cli", *argv[1:]]
    elif argv[0] == "python":
        argv = [sys.executable, *argv[1:]]
    expanded = []
    for a in argv:
        if "*" in a:  # material folders written by an earlier command of the section
            found = (p for p in glob.glob(os.path.join(ROOT, a)) if os.path.isdir(p))
            # Relative to the repository (the commands run there), as results record them.
            expanded += sorted(os.path.relpath(p, ROOT) for p in found)
        else:
            expanded.append(a)
    env = dict(os.environ)
    if threads:
        for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "TORCHINDUCTOR_COMPILE_THREADS"):
            env[var] = str(threads)
    print("$", show(cmd), flush=True)
    subprocess.run(expanded, check=True, cwd=ROOT, env=env)


def run_section(st: Settings, section: Section, threads: int | None) -> None:
    t = time.perf_counter()
    for cmd in section.commands:
        run(cmd, threads)
    path = record_path(st, section.name)
    record = {"commands": section.commands, "seconds": time.perf_counter() - t, "quick": st.quick}
    write_bytes(path, json.dumps(record, indent=2).encode(), force=True)


def _names(text: str, what: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in SECTIONS]
    if bad:
        raise SystemExit(
            f"error: unknown {what} section(s) {bad}; choose from {','.join(SECTIONS)}"
        )
    return names


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes and steps (smoke test)")
    ap.add_argument("--only", default=",".join(SECTIONS), help="comma-separated sections")
    ap.add_argument("--rerun", default="", help="sections to run although their output exists")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "results", help="result files")
    ap.add_argument(
        "--markdown", type=Path, help="page to write (default docs/results.md, or OUT/results.md)"
    )
    ap.add_argument("--threads", type=int, help="torch threads of every command")
    ap.add_argument(
        "--jobs",
        type=int,
        default=2,
        help="worker processes (one thread each) of every swatch evaluate (default 2)",
    )
    ap.add_argument("--dry-run", action="store_true", help="list what would run and stop")
    args = ap.parse_args(argv)
    only, rerun = _names(args.only, "--only"), _names(args.rerun, "--rerun")
    if args.jobs < 1:
        raise SystemExit(f"error: --jobs must be ≥ 1, got {args.jobs}")
    st = Settings(args.out.resolve(), args.quick, args.jobs)
    default_out = st.out == (ROOT / "docs" / "results").resolve()
    page = args.markdown or (ROOT / "docs" / "results.md" if default_out else st.out / "results.md")
    sections = build_sections(st)
    todo = [n for n in SECTIONS if n != "markdown" and (n in only or n in rerun)]
    for name in todo:
        sec = sections[name]
        cached = sec.done() and name not in rerun
        if args.dry_run:
            print(f"{name}: {'cached' if cached else 'would run'}")
            for c in sec.commands:
                print("   ", show(c))
            continue
        if cached:
            print(f"{name}: cached ({rel(sec.outputs[0])} exists; --rerun {name} to redo it)")
            continue
        st.out.mkdir(parents=True, exist_ok=True)
        try:
            run_section(st, sec, args.threads)
        except subprocess.CalledProcessError as e:
            # Every command writes its output atomically: earlier results are still intact.
            raise SystemExit(
                f"error: section {name} failed (exit {e.returncode}); nothing of it was recorded"
            ) from None
    if args.dry_run:
        return
    st.out.mkdir(parents=True, exist_ok=True)
    write_markdown(st, sections, page)
    print("wrote", page)


if __name__ == "__main__":
    main()
