"""The page docs/results.md from the sections' result files: every table, note and finding.

:func:`write_markdown` assembles the page; the functions before it each format one table or
list of lines from the JSON a section wrote (``None`` where a section has not run).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

from swatch.outputs import write_bytes
from tools.results.sections import (
    EVALUATED,
    ROOT,
    SECTIONS,
    UNSEEN_SECTIONS,
    Section,
    Settings,
    recorded_commands,
    rel,
    show,
    without_jobs,
)

KEYS = ("normal", "diffuse", "roughness", "specular", "render_rmse")

KEY_NAMES = {
    "normal": "Normals",
    "diffuse": "Diffuse",
    "roughness": "Roughness",
    "specular": "Specular",
    "render_rmse": "Renderings",
}

# reference/paper.tex, Table 1 (RMSE on synthetic SVBRDFs, one exemplar; smaller is better).
PAPER_TABLE1 = {
    "D18 no flash": {
        "normal": 0.045,
        "diffuse": 0.092,
        "roughness": 0.215,
        "specular": 0.016,
        "render_rmse": 0.122,
    },
    "Li17": {"render_rmse": 0.256},
    "Few-shot style transfer": {
        "normal": 0.043,
        "diffuse": 0.095,
        "roughness": 0.195,
        "specular": 0.015,
        "render_rmse": 0.124,
    },
    "Ours, D18 exemplar": {
        "normal": 0.04,
        "diffuse": 0.059,
        "roughness": 0.142,
        "specular": 0.021,
        "render_rmse": 0.086,
    },
    "Ours, GT exemplar": {
        "normal": 0.039,
        "diffuse": 0.028,
        "roughness": 0.056,
        "specular": 0.005,
        "render_rmse": 0.071,
    },
}

# The quality bar (docs/decisions.md).
BAR_CUT = 2.0  # diffuse and roughness RMSE: pretrained / ours

BAR_RENDER = 1.2  # render RMSE: best of mean/lookup / ours

BAR_SEAM = 1.1  # seam ratio of ours


def load(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.exists() else None


def mean_over(doc: dict, cond: str, key: str, names: list[str] | None = None) -> float | None:
    vals = [
        r[cond][key]
        for n, r in doc["per_material"].items()
        if (names is None or n in names) and cond in r and key in r[cond]
    ]
    return sum(vals) / len(vals) if vals else None


def duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min"


def f4(v: float | None) -> str:
    return "–" if v is None else f"{v:.4f}"


def ratio(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None or b <= 0 else a / b


def fx(r: float | None) -> str:
    return "–" if r is None else f"{r:.2f}×"


def material_names(doc: dict) -> str:
    return ", ".join(Path(m).name for m in doc["materials"])


def link(md_dir: Path, path: Path) -> str:
    return os.path.relpath(path, md_dir)


def command_block(st: Settings, section: Section) -> list[str]:
    used = recorded_commands(st, section.name)
    lines = ["```", *(show(c) for c in (used or section.commands)), "```", ""]
    if used is None:
        lines += [
            "_These files predate command records; the command above is what this version of "
            f"the script runs (`--rerun {section.name}` to refresh them)._",
            "",
        ]
    elif without_jobs(used) != without_jobs(section.commands):
        lines += [
            "_Produced by the command above; this version of the script would run:_",
            "",
            "```",
            *(show(c) for c in section.commands),
            "```",
            "",
            f"_(`python -m tools.make_results --rerun {section.name}` to refresh.)_",
            "",
        ]
    return lines


def not_run(section: Section) -> list[str]:
    return [
        f"_Not run in this version._ Run it with "
        f"`python -m tools.make_results --only {section.name}`, which runs:",
        "",
        "```",
        *(show(c) for c in section.commands),
        "```",
        "",
    ]


def weights_note(doc: dict) -> str:
    """Which networks a section used, and whether they are still the shipped ones."""
    used = doc.get("weights_sha256")
    if not used:
        return "Networks: not recorded (run before results stored the weights' hashes)."
    from swatch.net.weights import file_sha256

    parts = []
    for kind, sha in used.items():
        if sha is None:
            continue
        shipped = ROOT / "weights" / f"{kind}.safetensors"
        now = file_sha256(shipped) if shipped.exists() else None
        state = "the shipped file" if sha == now else "**stale**: not the shipped file"
        parts.append(f"{kind} `{sha[:12]}` ({state})")
    return "Networks: " + ", ".join(parts) + "." if parts else ""


# How the fine-tune defaults of runs made before results recorded them (before 2026-12-16)
# differ from today's: not at all so far (fields added since keep the old behaviour by default).
# Add a field here when a default changes, so those sections are flagged.
LEGACY_FINETUNE_DEFAULTS: dict = {}


def _leaves(settings: dict) -> dict:
    """Fine-tune settings by name: the nested groups of today's records (``{"optim": {"lr": ..}}``)
    and the flat fields of older ones (``{"lr": ..}``) both give ``{"lr": ..}``."""
    out: dict = {}
    for k, v in settings.items():
        out.update(_leaves(v) if isinstance(v, dict) else {k: v})
    return out


def finetune_note(doc: dict) -> str:
    """Whether the run used today's fine-tune defaults; names the fields that differ."""
    from swatch.eval.cache import finetune_defaults

    now = _leaves(finetune_defaults())
    used = _leaves(doc.get("finetune_defaults", {**now, **LEGACY_FINETUNE_DEFAULTS}))
    changed = [
        f"{k} {used.get(k)!r} (now {now[k]!r})" for k in now if used.get(k, now[k]) != now[k]
    ]
    note = (
        "" if not changed else " **Stale fine-tune defaults**: run with " + ", ".join(changed) + "."
    )
    if "finetune_defaults" not in doc:  # recorded since 2026-12-16, with the banded MS-SSIM blur
        note += (
            " Made before the banded MS-SSIM blur (2026-12-16), with pytorch-msssim's own blur:"
            " a re-run today differs by float-rounding noise, a few per cent per material"
            " (docs/decisions.md)."
        )
    return note


def evaluate_block(st: Settings, section: Section, md_dir: Path, doc: dict) -> list[str]:
    from swatch.eval.markdown import curve_table, markdown_table, prior_vs_random_markdown

    folder = st.out / section.name
    cfg = doc["config"]
    lines = command_block(st, section)
    lines += [
        f"Materials: {material_names(doc)}; {cfg['photo_size']}-px photos under the "
        f"{cfg['lighting']} lighting, {cfg['k']} {cfg['exemplar_source']} exemplar(s) of "
        f"{cfg['exemplar_size']} px, {cfg['iterations']} fine-tune steps, seeds {cfg['seeds']}. "
        f"Total wall time {duration(doc['seconds'])}. {weights_note(doc)}{finetune_note(doc)}",
        "",
        markdown_table(doc["summary"], cfg["conditions"]),
        "",
    ]
    grids = sorted(folder.glob("grid_*.png"))
    if grids:
        lines += [
            "Error grids (GT | each condition under a novel light, |error| below): "
            + ", ".join(f"[{g.stem[5:]}]({link(md_dir, g)})" for g in grids)
            + ".",
            "",
        ]
    if doc.get("convergence"):
        lines += [
            f"RMSE after N fine-tune steps (one fine-tune per condition, scored at each step; "
            f"mean over {len(doc['convergence'])} material(s)):",
            "",
            curve_table(doc["convergence"]),
            "",
            f"![convergence]({link(md_dir, folder / 'convergence.png')})",
            "",
        ]
    if "ours" in cfg["conditions"] and "random_init" in cfg["conditions"]:
        # The curve table above already holds both inits: only the per-material part.
        pvr = prior_vs_random_markdown(doc, with_curves=False).split("\n", 2)[2]
        lines += ["**Prior vs random initialisation.** " + pvr.strip(), ""]
    return lines


def ambient_vs_block(a: dict, b: dict, label_a: str, label_b: str, conds: list[str]) -> list[str]:
    """Render and diffuse RMSE of the same conditions in two sections, on their common materials."""
    common = sorted(set(a["per_material"]) & set(b["per_material"]))
    if not common:
        return []
    lines = [
        f"Same materials ({', '.join(common)}) in both settings:",
        "",
        f"| condition | render RMSE {label_a} | render RMSE {label_b} | ratio "
        f"| diffuse {label_a} | diffuse {label_b} |",
        "|---|---|---|---|---|---|",
    ]
    for c in conds:
        ra, rb = mean_over(a, c, "render_rmse", common), mean_over(b, c, "render_rmse", common)
        da, db = mean_over(a, c, "diffuse", common), mean_over(b, c, "diffuse", common)
        if ra is None or rb is None:
            continue
        lines.append(f"| {c} | {f4(ra)} | {f4(rb)} | {fx(ratio(rb, ra))} | {f4(da)} | {f4(db)} |")
    return [*lines, ""]


def per_case_table(doc: dict, key: str = "render_rmse") -> list[str]:
    """One row per material × seed: ``key`` of every condition, the lowest in bold, and how
    many rows the network (``ours``) wins against every other method."""
    conds = [c for c in doc["config"]["conditions"] if c != "pretrained"]
    rows = doc["per_material"]
    if not rows or "ours" not in conds:
        return []
    lines = [
        f"Per material ({key.replace('_', ' ')}; lowest in bold):",
        "",
        "| material | " + " | ".join(conds) + " |",
        "|---|" + "---|" * len(conds),
    ]
    wins = 0
    for name, by_cond in rows.items():
        vals = {c: by_cond[c][key] for c in conds if c in by_cond}
        best = min(vals.values())
        wins += vals.get("ours") == best
        cells = [f"**{f4(vals[c])}**" if vals[c] == best else f4(vals[c]) for c in vals]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", f"ours is lowest on {wins} of {len(rows)} rows.", ""]
    return lines


def exposure_table(doc: dict) -> list[str]:
    lines = [
        f"{doc['photo_size']}-px ambient render of {Path(doc['material']).name} scaled by 2^EV; "
        + (
            "pre-trained net, no fine-tuning:"
            if not doc["iterations"]
            else f"{doc['iterations']} fine-tune steps:"
        ),
        "",
        "| EV | auto gain (ideal 2^-EV) | diffuse RMSE auto | diffuse RMSE none |",
        "|---|---|---|---|",
    ]
    for r in doc["rows"]:
        lines.append(
            f"| {r['ev']:+d} | {r['gain']:.3f} ({r['ideal_gain']:.3f}) | "
            f"{r['diffuse_rmse_auto']:.4f} | {r['diffuse_rmse_none']:.4f} |"
        )
    return [*lines, ""]


FIT_INTRO = (
    "`--method net`'s default fine-tune from the shipped prior, seed 0, on the demo wall (its "
    "three 256-px exemplars) and three tuning materials (a 512-px photo, one 256-px exemplar). "
    "Per exemplar and map, RMSE on fresh renders of that exemplar drawn as its fine-tune draws "
    "its training targets (*train renders*), on the photo's pixels of that material with the "
    "512-px tiles and with one pass over the whole photo (what the net runs on photos up to "
    "2048²), beside the exemplar's own spread (standard deviation) and the error of its mean "
    "map on the photo. A map whose error on its own training renders is above its spread is "
    "not fitted: a constant would score better. `specular_high`: the pixels whose true "
    "specular exceeds 0.3 (bare metal)."
)


def regions_table(doc: dict) -> list[str]:
    runs = doc["runs"]
    plain, ruled = runs["plain"], runs["regions"]
    names = list(ruled["regions"])
    method = doc.get("method", "net")
    # The patch method honours regions while matching: its bar is the tighter one.
    bar = 1.2 if method == "patch" else 1.5
    if method == "net":
        how = (
            f"`--method net`, {doc['iterations']} fine-tune steps, one fine-tune for both runs "
            "(the regions run reuses its weights, `--no-finetune`; the regions correct the "
            "result's statistics)"
        )
    else:
        how = f"`--method {method}` (the regions restrict what each pixel may copy)"
    lines = [
        f"384-px wall of `swatch.demo.build_regions_scene`: {', '.join(names)}, one colour in "
        f"the photo away from highlights; {how}. RMSE against the truth inside each region, at "
        f"least {doc['erode_px']} px from its edge; spread = the standard deviation of that "
        f"exemplar's own map; bar: RMSE ≤ {bar} × spread.",
        "",
        "| region | map | exemplar spread | RMSE without regions (× spread) | "
        "RMSE with `--regions` (× spread) | mean truth / without / with |",
        "|---|---|---|---|---|---|",
    ]
    for name in names:
        for m in ("roughness", "specular"):
            a, b = plain["regions"][name][m], ruled["regions"][name][m]
            lines.append(
                f"| {name} | {m} | {a['exemplar_std']:.4f} | {a['rmse']:.4f} ({a['ratio']:.1f}×) "
                f"| {b['rmse']:.4f} ({b['ratio']:.1f}×) {verdict(b['ratio'] <= bar)} | "
                f"{a['truth_mean']:.3f} / {a['pred_mean']:.3f} / {b['pred_mean']:.3f} |"
            )
    t_plain, t_ruled = plain["timings"], ruled["timings"]
    read, step = t_ruled.get("regions_read_s", 0.0), t_ruled.get("regions_s", 0.0)
    if method == "net":
        parts = (
            f"fine-tune {t_plain.get('finetune_s', 0):.0f} s, "
            f"inference {t_plain.get('inference_s', 0):.0f} s"
        )
    else:
        parts = f"the method {t_plain.get(f'{method}_s', 0):.1f} s"
    lines += [
        "",
        "Time (2-core AMD EPYC, shared with other jobs): the plain transfer took "
        f"{t_plain['total_s']:.1f} s ({parts}, deciding assignment.png "
        f"{t_plain['regions_s']:.2f} s). In the regions run, reading the regions took "
        f"{read:.2f} s and deciding the assignment (and, for the network, constraining the "
        f"maps) {step:.2f} s: {(read + step) / t_plain['total_s']:.2%} of the plain transfer's "
        "time (bar ≤ 20 %). Pixels whose assignment.png names the true material: "
        f"{plain['assignment_accuracy']:.1%} without regions (the photo cannot tell the two "
        "apart), "
        f"{ruled['assignment_accuracy']:.1%} with.",
        "",
    ]
    return lines


def verdict(ok: bool) -> str:
    return "**PASS**" if ok else "**FAIL**"


def per_seed_cut(q: dict, key: str, seed: int) -> float | None:
    """Pretrained / ours mean ``key`` RMSE over the materials of one seed (cases ``*_s{seed}``)."""
    rows = [r for n, r in q["per_material"].items() if n.endswith(f"_s{seed}")]
    rows = [r for r in rows if "pretrained" in r and "ours" in r]
    if not rows:
        return None
    pre = sum(r["pretrained"][key] for r in rows) / len(rows)
    ours = sum(r["ours"][key] for r in rows) / len(rows)
    return ratio(pre, ours)


def quality_bar(q: dict | None) -> list[str]:
    """The quality bar's checks, computed from the quality section."""
    if q is None or "ours" not in q["summary"]:
        return ["- the quality section has not been run: the quality bar cannot be checked."]
    s, lines = q["summary"], []
    p1 = PAPER_TABLE1["D18 no flash"]
    p2 = PAPER_TABLE1["Ours, GT exemplar"]
    seeds = q["config"].get("seeds", [0])
    if "pretrained" in s:
        for k in ("diffuse", "roughness"):
            r = ratio(s["pretrained"][k], s["ours"][k])
            paper = p1[k] / p2[k]
            spread = ""
            if len(seeds) > 1:  # the bar is on the mean; each seed's own cut shows its noise
                cuts = ", ".join(f"s{a} {fx(per_seed_cut(q, k, a))}" for a in seeds)
                spread = f" ({len(seeds)} seeds; per seed {cuts})"
            lines.append(
                f"- {verdict(r is not None and r >= BAR_CUT)} {k} RMSE cut by fine-tuning: "
                f"pretrained {f4(s['pretrained'][k])} → ours {f4(s['ours'][k])} = {fx(r)}"
                f"{spread} (bar ≥ {BAR_CUT:g}×; paper Table 1: D18 no flash {p1[k]} → ours with "
                f"a GT exemplar {p2[k]} = {paper:.1f}×)"
            )
    base = {c: s[c]["render_rmse"] for c in ("mean", "lookup", "patch") if c in s}
    if base:
        best = min(base, key=base.get)
        r = ratio(base[best], s["ours"]["render_rmse"])
        absent = (
            ""
            if "patch" in base
            else "; the patch method, not run here, is compared in docs/methods.md"
        )
        lines.append(
            f"- {verdict(r is not None and r >= BAR_RENDER)} re-rendering RMSE: ours "
            f"{f4(s['ours']['render_rmse'])} vs the best non-neural baseline of this section "
            f"({best}) {f4(base[best])} = {fx(r)} better (bar ≥ {BAR_RENDER:g}×{absent})"
        )
    seam = s["ours"].get("seam_ratio")
    if seam is not None:
        per = {n: r["ours"]["seam_ratio"] for n, r in q["per_material"].items() if "ours" in r}
        worst = max(per, key=per.get)
        lines.append(
            f"- {verdict(seam <= BAR_SEAM)} seam ratio of ours: {seam:.2f} mean over "
            f"materials (bar ≤ {BAR_SEAM:g}); worst {worst} {per[worst]:.2f}"
        )
    return lines


def paper_comparison(q: dict | None, cap: dict | None) -> list[str]:
    cols = list(PAPER_TABLE1)
    ours_cols = []
    if q is not None:
        for c, label in (("pretrained", "this: pretrained"), ("ours", "this: ours, GT exemplar")):
            if c in q["summary"]:
                ours_cols.append((label, q["summary"][c]))
    if cap is not None and "ours" in cap["summary"]:
        ours_cols.append(("this: ours, capture exemplar", cap["summary"]["ours"]))
    head = [*cols, *(label for label, _ in ours_cols)]
    lines = ["| RMSE | " + " | ".join(head) + " |", "|---|" + "---|" * len(head)]
    for k in KEYS:
        cells = [str(PAPER_TABLE1[c].get(k, "")) for c in cols]
        cells += [f"{row[k]:.3f}" if k in row else "" for _, row in ours_cols]
        lines.append(f"| {KEY_NAMES[k]} | " + " | ".join(cells) + " |")
    return lines


def worse_than_mean(q: dict) -> list[str]:
    out = []
    for k in ("diffuse", "roughness", "render_rmse"):
        bad = [
            f"{n} ({r['ours'][k]:.4f} vs {r['mean'][k]:.4f})"
            for n, r in q["per_material"].items()
            if "ours" in r and "mean" in r and r["ours"][k] > r["mean"][k]
        ]
        if bad:
            out.append(
                f"- ours is worse than the constant mean material on {KEY_NAMES[k].lower()} "
                f"for {len(bad)}/{len(q['per_material'])} materials: {', '.join(bad)}."
            )
    return out


def convergence_lines(doc: dict) -> list[str]:
    from swatch.eval.curves import curves_by_init, mean_curve

    curves = curves_by_init(doc.get("convergence", {}))
    m = mean_curve(curves, "prior", "render_rmse")
    if len(m) < 2:
        return []
    steps = sorted(m)
    first, last = steps[0], steps[-1]
    drop = m[first] - m[last]
    parts = []
    for st in steps[1:-1]:
        share = (m[first] - m[st]) / drop if abs(drop) > 1e-12 else float("nan")
        parts.append(f"{share:.0%} of the change by step {st}")
    secs = mean_curve(curves, "prior", "seconds")
    return [
        f"- mean re-rendering RMSE goes {m[first]:.4f} (step {first}) → {m[last]:.4f} "
        f"(step {last}), {'a drop' if drop > 0 else 'a rise'} of {abs(drop):.4f}"
        + (f"; {', '.join(parts)}" if parts and not math.isnan(drop) else "")
        + (f"; {last} steps take {duration(secs[last])} here" if last in secs else "")
        + '. The paper: "most of the improvement occurs within a few hundred iterations"; '
        '"the error quickly drops in less than 100 training iterations" (1000 iterations, about '
        "2 minutes on a 1080 Ti)."
    ]


def prior_vs_random_lines(doc: dict) -> list[str]:
    from swatch.eval.curves import curves_by_init, mean_curve

    curves = curves_by_init(doc.get("convergence", {}))
    curves = {n: c for n, c in curves.items() if "prior" in c and "random" in c}
    if not curves:
        return []
    out = []
    for st in sorted({100, doc["config"]["iterations"]}):
        cells = []
        for k in ("diffuse", "roughness", "render_rmse"):
            p = mean_curve(curves, "prior", k).get(st)
            r = mean_curve(curves, "random", k).get(st)
            if p is None or r is None:
                continue
            cells.append(f"{KEY_NAMES[k].lower()} {p:.4f} vs {r:.4f} ({fx(ratio(r, p))})")
        if cells:
            out.append(f"- after {st} steps, prior vs random init: " + "; ".join(cells) + ".")
    return out


def ablation_lines(a: dict) -> list[str]:
    s = a["summary"]
    if "ours" not in s or "no_augment" not in s:
        return []
    better = [KEY_NAMES[k].lower() for k in KEYS if s["ours"][k] < s["no_augment"][k]]
    worse = [KEY_NAMES[k].lower() for k in KEYS if s["ours"][k] > s["no_augment"][k]]
    return [
        f"- with two exemplars, augmentation (ours) vs none: lower RMSE on "
        f"{', '.join(better) or 'no metric'}, higher on {', '.join(worse) or 'no metric'} "
        f"(render {f4(s['ours']['render_rmse'])} vs {f4(s['no_augment']['render_rmse'])}). The "
        "paper's ablation (its Fig. of the golden door) shows that without augmentation the "
        "exemplar's appearance spreads uniformly over the surface."
    ]


def failure_case_lines(q: dict | None, mixed: dict | None, cap: dict | None) -> list[str]:
    out = []
    if mixed is not None and q is not None:
        common = sorted(set(q["per_material"]) & set(mixed["per_material"]))
        a = mean_over(q, "ours", "render_rmse", common)
        b = mean_over(mixed, "ours", "render_rmse", common)
        da = mean_over(q, "ours", "diffuse", common)
        db = mean_over(mixed, "ours", "diffuse", common)
        simple = [c for c in ("mean", "lookup", "patch") if c in mixed["summary"]]
        base = [
            c
            for c in simple
            if c in mixed["summary"]
            and mixed["summary"][c]["render_rmse"]
            < mixed["summary"].get("ours", {}).get("render_rmse", 0)
        ]
        out.append(
            '- **Illumination gradients** (paper: the method "assumes that the large-scale input '
            "is captured under largely uniform lighting … large illumination gradients pollute "
            'the SVBRDF maps"): the mixed section adds a ±25 % horizontal gradient, three area '
            f"lights and a sky term. Ours goes from render RMSE {f4(a)} to {f4(b)} "
            f"({fx(ratio(b, a))}) and diffuse RMSE {f4(da)} to {f4(db)} ({fx(ratio(db, da))}); "
            + (
                f"under mixed lighting it is beaten by {', '.join(base)}."
                if base
                else f"it still beats {' and '.join(simple)} there."
            )
        )
    if q is not None and "lookup" in q["summary"]:
        wins = [
            n
            for n, r in q["per_material"].items()
            if "ours" in r and "lookup" in r and r["ours"]["roughness"] < r["lookup"]["roughness"]
        ]
        out.append(
            "- **Similar colours and textures** (paper: shininess of a metal disk transferred to "
            "stones of similar appearance): no section builds that case, but the nearest-colour "
            "lookup maps equal appearance to equal maps by construction; ours beats it on "
            f"roughness on {len(wins)}/{len(q['per_material'])} materials"
            + (f" ({', '.join(wins)})" if wins else "")
            + "."
        )
    out.append(
        '- **Cast shadows** (paper: "we cannot handle cast shadows, or any other phenomenon that '
        'requires more than a normal/bump map"): neither the ambient nor the mixed renderer here '
        "casts shadows, so no section measures this limitation."
    )
    if cap is not None and q is not None and "ours" in cap["summary"]:
        common = sorted(set(q["per_material"]) & set(cap["per_material"]))
        a = mean_over(q, "ours", "render_rmse", common)
        b = mean_over(cap, "ours", "render_rmse", common)
        p = PAPER_TABLE1["Ours, D18 exemplar"]["render_rmse"]
        g = PAPER_TABLE1["Ours, GT exemplar"]["render_rmse"]
        out.append(
            f"- **Captured exemplars**: on {', '.join(common) or 'no common material'}, ours "
            f"with flash-captured exemplars has render RMSE {f4(b)} vs {f4(a)} with GT crops "
            f"({fx(ratio(b, a))}); the paper: {p} vs {g} ({p / g:.2f}×)."
        )
    return out


def prior_lines(priors: dict[str, dict]) -> list[str]:
    out = []
    for scene, d in priors.items():
        m = d["metrics"]
        net = m["network"]
        beats = [
            KEY_NAMES[k].lower()
            for k in KEYS
            if net[k] < m["mean"][k] and net[k] < m["constant"][k]
        ]
        not_ = [KEY_NAMES[k].lower() for k in KEYS if KEY_NAMES[k].lower() not in beats]
        out.append(
            f"- {scene} prior ({d.get('steps')} pre-training steps, {d['count']} unseen "
            f"procedural materials): beats both the constant and the per-image oracle mean on "
            f"{', '.join(beats) or 'no metric'}"
            + (f"; not on {', '.join(not_)}" if not_ else "")
            + f" (render {net['render_rmse']:.4f} vs mean {m['mean']['render_rmse']:.4f}, "
            f"constant {m['constant']['render_rmse']:.4f})."
        )
    return out


def procedural_lines(proc: dict, q: dict | None) -> list[str]:
    s = proc["summary"]
    if "ours" not in s or "pretrained" not in s:
        return []
    line = (
        f"- on procedural materials (the pre-training distribution) fine-tuning cuts diffuse "
        f"RMSE {fx(ratio(s['pretrained']['diffuse'], s['ours']['diffuse']))} and roughness "
        f"{fx(ratio(s['pretrained']['roughness'], s['ours']['roughness']))}"
    )
    if q is not None and "ours" in q["summary"] and "pretrained" in q["summary"]:
        qs = q["summary"]
        line += (
            f", vs {fx(ratio(qs['pretrained']['diffuse'], qs['ours']['diffuse']))} and "
            f"{fx(ratio(qs['pretrained']['roughness'], qs['ours']['roughness']))} on the real "
            "materials of the quality section"
        )
    return [line + "."]


def exposure_lines(e: dict) -> list[str]:
    err = max(abs(r["gain"] / r["ideal_gain"] - 1) for r in e["rows"])
    auto = [r["diffuse_rmse_auto"] for r in e["rows"]]
    none = [r["diffuse_rmse_none"] for r in e["rows"]]
    return [
        f"- `--exposure auto` recovers the exposure within {err:.0%} of the ideal gain at "
        f"−1…+1 EV; diffuse RMSE with it spans {min(auto):.4f}–{max(auto):.4f}, without it "
        f"{min(none):.4f}–{max(none):.4f}."
    ]


def network_facts() -> str:
    try:
        from swatch.net.unet import count_parameters
        from swatch.net.weights import load_weights

        model, info = load_weights(ROOT / "weights" / "ambient.safetensors")
        steps = info.get("total_steps", info.get("steps"))  # staged runs record the total
        n = count_parameters(model) / 1e6
        return (
            f"the shipped ambient net has {n:.1f} M parameters (ngf = {model.config.ngf}) and was "
            f"pre-trained for {steps} steps on procedural materials on a CPU"
        )
    except Exception as e:  # the page must still build without weights
        return f"the shipped weights could not be read ({type(e).__name__})"


def section_block(
    st: Settings,
    sec: Section,
    md_dir: Path,
    docs: dict[str, dict | None],
    priors: dict[str, dict],
    exposure: dict | None,
) -> list[str]:
    """One section's lines below its heading."""
    from swatch.eval.prior import markdown as prior_markdown

    name = sec.name
    if not sec.done():
        return not_run(sec)
    parts: list[str] = []
    if name in docs:
        parts += evaluate_block(st, sec, md_dir, docs[name])
        if name in ("mixed", *UNSEEN_SECTIONS) and docs["quality"] is not None:
            parts += ambient_vs_block(
                docs["quality"],
                docs[name],
                "ambient",
                name,
                ["pretrained", "ours", "mean", "lookup", "patch"],
            )
        if name in ("mixed", *UNSEEN_SECTIONS):
            parts += per_case_table(docs[name])
        if name == "capture" and docs["quality"] is not None:
            parts += ambient_vs_block(
                docs["quality"],
                docs[name],
                "GT exemplar",
                "capture",
                ["ours", "mean", "lookup"],
            )
    elif name == "prior":
        parts += command_block(st, sec)
        for d in priors.values():
            parts += [prior_markdown(d), ""]
    elif name == "exposure":
        parts += command_block(st, sec)
        parts += exposure_table(exposure)
    elif name == "regions":
        parts += command_block(st, sec)
        parts += regions_table(load(st.out / "regions.json"))
        if (st.out / "regions_net.json").exists():
            parts += regions_table(load(st.out / "regions_net.json"))
    elif name == "fit" and (st.out / "fit.md").exists():
        parts += command_block(st, sec)
        parts += [FIT_INTRO, "", *(st.out / "fit.md").read_text().splitlines(), ""]
    return parts


def findings(
    docs: dict[str, dict | None], priors: dict[str, dict], exposure: dict | None
) -> list[str]:
    """The discussion's findings, computed from the sections that exist."""
    q = docs["quality"]
    notes: list[str] = []
    if q is not None and "mean" in q["summary"]:
        notes += worse_than_mean(q)
    if q is not None:
        notes += prior_vs_random_lines(q)
    if docs["long"] is not None:
        notes += convergence_lines(docs["long"])
    if docs["ablation"] is not None:
        notes += ablation_lines(docs["ablation"])
    if docs["procedural"] is not None:
        notes += procedural_lines(docs["procedural"], q)
    notes += prior_lines(priors)
    if exposure is not None:
        notes += exposure_lines(exposure)
    return notes


def write_markdown(st: Settings, sections: dict[str, Section], path: Path) -> None:
    md_dir = path.parent
    docs = {n: load(st.out / n / "metrics.json") for n in EVALUATED}
    priors = {
        s: d for s in ("ambient", "flash") if (d := load(st.out / f"prior_{s}.json")) is not None
    }
    exposure = load(st.out / "exposure.json")
    parts = [
        "# Results",
        "",
        "Generated by `python -m tools.make_results` from the files under "
        f"`{rel(st.out)}/`; nothing on this page is written by hand. Each section shows the "
        "exact command that produced it. Figures are means over the listed materials; lower is "
        "better except SSIM. Rebuild the page with `python -m tools.make_results --only "
        "markdown`; rerun a section with `--rerun SECTION`.",
        "",
    ]
    if st.quick:
        parts += ["**Quick smoke run (`--quick`): tiny sizes and step counts, not results.**", ""]
    for i, name in enumerate(SECTIONS[:-1], 1):
        sec = sections[name]
        parts += [f"## {i}. {sec.title}", ""]
        parts += section_block(st, sec, md_dir, docs, priors, exposure)
    q = docs["quality"]
    parts += ["## Discussion", "", "Computed from the sections above.", ""]
    parts += ["**Quality bar** (quality section):", "", *quality_bar(q), ""]
    parts += [
        "**Against the paper's Table 1** (paper: synthetic SVBRDFs, one exemplar; D18 = the "
        "single-image network of Deschaintre et al. 2018 retrained without flash, Li17 = Li et "
        "al. 2017, render error only; this version: the real materials of the quality and "
        "capture sections):",
        "",
        *paper_comparison(q, docs["capture"]),
        "",
    ]
    notes = findings(docs, priors, exposure)
    if notes:
        parts += ["**Findings:**", "", *notes, ""]
    parts += [
        "**The paper's failure cases** (paper §Limitations) against the mixed and capture "
        "sections:",
        "",
        *failure_case_lines(q, docs["mixed"], docs["capture"]),
        "",
        "**Scale of the comparison.** The paper's network is \"pre-trained for 800.000 "
        'iterations, which took around 8 days on a 1080TI graphics card" on artist-designed '
        f"materials; {network_facts()}.",
        "",
    ]
    text = "\n".join(parts).rstrip() + "\n"
    write_bytes(path, text.encode(), force=True)
