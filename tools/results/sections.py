"""The sections of docs/results.md: what each one runs, where its files and records lie.

:func:`build_sections` gives every section's commands (first word ``swatch`` or ``python``,
paths as typed from the repository root) and outputs; a section whose outputs exist is cached.
:func:`recorded_commands` reads back the commands that produced a section's files.
"""

from __future__ import annotations

import json
import shlex
from dataclasses import dataclass
from pathlib import Path

from swatch.defaults import DEFAULT_ITERATIONS

ROOT = Path(__file__).resolve().parents[2]

DATA = ROOT.parent / "shared" / "data"

QUALITY = [
    "ambientcg_via_renderer_rs/Bricks102_1K-JPG",
    "ambientcg_via_renderer_rs/Ground054_1K-JPG",
    "ambientcg_via_simonwadsack/bark",
    "ambientcg_via_simonwadsack/facade",
    "polyhaven_via_wirehouse/metal_plate_02",
    "polyhaven_via_wirehouse/rusty_metal_05",
]

LONG = QUALITY[:2]  # RMSE after 0 … 1000 steps on Bricks102 and Ground054

ABLATION = [QUALITY[0], QUALITY[3], QUALITY[5]]  # surfaces with several materials in them

CAPTURE = [QUALITY[0], QUALITY[2], QUALITY[5]]

EXPOSURE = QUALITY[0]

# Tuning materials (never the quality bar's) whose fine-tunes the fit section diagnoses.
FIT = [
    "ambientcg_via_simonwadsack/mossyrock",
    "polyhaven_via_liminal/interior_concrete_wall_001",
    "ambientcg_via_renderer_rs/Metal049A_1K-JPG",
]

# Procedural test materials: past pre-training's validation seeds (VALIDATION_SEED_BASE + i) and
# the prior report's (+ REPORT_SEED_OFFSET + i); training seeds stay below VALIDATION_SEED_BASE.
PROCEDURAL_SEED_OFFSET = 20_000

SECTIONS = (
    "quality",
    "long",
    "ablation",
    "mixed",
    "capture",
    "procedural",
    "prior",
    "exposure",
    "regions",
    "raking",
    "overcast",
    "soft",
    "fit",
    "markdown",
)

# The sections under lightings no network saw: the patch method (which fits one point light to
# the photo) beside the network and the simple baselines.
UNSEEN_CONDITIONS = "pretrained,ours,mean,lookup,patch"

UNSEEN_SECTIONS = {
    "raking": "Unseen lighting: a raking lamp",
    "overcast": "Unseen lighting: an overcast sky",
    "soft": "Unseen lighting: soft coloured lamps, a sky and a gradient",
}

EVALUATED = ("quality", "long", "ablation", "mixed", "capture", "procedural", *UNSEEN_SECTIONS)


@dataclass
class Settings:
    out: Path
    quick: bool
    jobs: int = 2  # worker processes of every `swatch evaluate`

    @property
    def photo(self) -> str:
        return "256" if self.quick else "1024"

    def materials(self, names: list[str]) -> list[str]:
        return [rel(DATA / m) for m in (names[:1] if self.quick else names)]


@dataclass
class Section:
    name: str
    title: str
    commands: list[list[str]]  # first word "swatch" or "python"; paths relative to the repo
    outputs: list[Path]

    def done(self) -> bool:
        return all(p.exists() for p in self.outputs)


def rel(path: Path) -> str:
    """``path`` as typed from the repository root (``../shared/data/…``, ``docs/results/…``)."""
    path = Path(path).resolve()
    for base, prefix in ((ROOT, ""), (ROOT.parent, "../")):
        try:
            return prefix + str(path.relative_to(base.resolve()))
        except ValueError:
            continue
    return str(path)


def _evaluate(st: Settings, name: str, materials: list[str], *options: str) -> list[str]:
    out = ["swatch", "evaluate", *materials, "-o", rel(st.out / name), *options]
    return [*out, "--jobs", str(st.jobs), "--force"]


def without_jobs(commands: list[list[str]]) -> list[list[str]]:
    """``commands`` less the ``--jobs N`` of ``swatch evaluate``: the number of worker processes
    changes wall times, not results, so it must not make a recorded section look outdated."""
    out = []
    for cmd in commands:
        cmd = list(cmd)
        if cmd[:2] == ["swatch", "evaluate"]:
            for flag in ("--jobs", "-j"):
                while flag in cmd:
                    i = cmd.index(flag)
                    del cmd[i : i + 2]
        out.append(cmd)
    return out


def _steps(full: str, quick: str, st: Settings) -> str:
    return quick if st.quick else full


def materials_dir(st: Settings) -> Path:
    """Where ``procedural`` writes its ``swatch synth`` materials (gitignored ``runs/``)."""
    return st.out / "_materials" if st.quick else ROOT / "runs" / "results_materials"


def build_sections(st: Settings) -> dict[str, Section]:
    from swatch.train.pretrain.data import VALIDATION_SEED_BASE

    q = st.quick
    it = "2" if q else str(DEFAULT_ITERATIONS)
    sec: dict[str, Section] = {}
    sec["quality"] = Section(
        "quality",
        "Guided transfer against baselines (Table 1 protocol)",
        [
            _evaluate(
                st,
                "quality",
                st.materials(QUALITY),
                *("--photo-size", st.photo, "--iterations", it),
                *("--conditions", "pretrained,ours,random_init,mean,lookup"),
                *("--convergence", _steps(f"0,50,100,250,{DEFAULT_ITERATIONS}", "0,1,2", st)),
                # One seed moves the bar's diffuse cut by about its gap to the bar (decisions.md).
                *("--seeds", _steps("0,1,2", "0", st)),
            )
        ],
        [st.out / "quality" / "metrics.json"],
    )
    sec["long"] = Section(
        "long",
        "Convergence of the fine-tune up to 1000 steps",
        [
            _evaluate(
                st,
                "long",
                st.materials(LONG),
                *("--photo-size", st.photo, "--iterations", "3" if q else "1000"),
                *("--conditions", "ours"),
                *("--convergence", _steps("0,50,100,250,500,1000", "0,1,3", st)),
            )
        ],
        [st.out / "long" / "metrics.json"],
    )
    sec["ablation"] = Section(
        "ablation",
        "Ablation: exemplar augmentation with two exemplars",
        [
            _evaluate(
                st,
                "ablation",
                st.materials(ABLATION),
                *("--photo-size", st.photo, "--iterations", it, "-k", "2"),
                *("--conditions", "no_augment,ours", "--convergence", ""),
            )
        ],
        [st.out / "ablation" / "metrics.json"],
    )
    sec["mixed"] = Section(
        "mixed",
        "Unseen lighting: area lights, sky and an illumination gradient",
        [
            _evaluate(
                st,
                "mixed",
                st.materials(QUALITY),
                *("--photo-size", st.photo, "--iterations", it, "--lighting", "mixed"),
                *("--conditions", UNSEEN_CONDITIONS, "--convergence", ""),
            )
        ],
        [st.out / "mixed" / "metrics.json"],
    )
    for lighting, title in UNSEEN_SECTIONS.items():
        sec[lighting] = Section(
            lighting,
            title,
            [
                _evaluate(
                    st,
                    lighting,
                    st.materials(QUALITY),
                    *("--photo-size", st.photo, "--iterations", it, "--lighting", lighting),
                    *("--conditions", UNSEEN_CONDITIONS, "--convergence", ""),
                )
            ],
            [st.out / lighting / "metrics.json"],
        )
    sec["capture"] = Section(
        "capture",
        "Exemplars from flash capture instead of ground truth",
        [
            _evaluate(
                st,
                "capture",
                st.materials(CAPTURE),
                *("--photo-size", st.photo, "--iterations", it),
                *("--exemplar-source", "capture"),
                *("--conditions", "ours,mean,lookup", "--convergence", ""),
            )
        ],
        [st.out / "capture" / "metrics.json"],
    )
    count, size = (1, 256) if q else (4, 512)
    seed = VALIDATION_SEED_BASE + PROCEDURAL_SEED_OFFSET
    mats = materials_dir(st) / "procedural"
    sec["procedural"] = Section(
        "procedural",
        "Procedural materials (the pre-training distribution, unseen seeds)",
        [
            ["swatch", "synth", "-o", rel(mats), "--count", str(count), "--size", str(size)]
            + ["--seed", str(seed), "--force"],
            _evaluate(
                st,
                "procedural",
                [f"{rel(mats)}/*_s*"],  # expanded by run() (the names carry the family)
                *("--photo-size", str(size), "--iterations", it),
                *("--conditions", "pretrained,ours,random_init,mean,lookup"),
                *("--convergence", _steps(f"0,50,100,250,{DEFAULT_ITERATIONS}", "0,1,2", st)),
            ),
        ],
        [st.out / "procedural" / "metrics.json"],
    )
    sec["prior"] = Section(
        "prior",
        "The priors against trivial predictors",
        [
            ["python", "-m", "tools.prior_report"]
            + ["--weights", rel(ROOT / "weights" / f"{scene}.safetensors"), "--scene", scene]
            + ["--count", "2" if q else "64", "--json", rel(st.out / f"prior_{scene}.json")]
            for scene in ("ambient", "flash")
        ],
        [st.out / f"prior_{scene}.json" for scene in ("ambient", "flash")],
    )
    sec["exposure"] = Section(
        "exposure",
        "Exposure correction (`--exposure auto`)",
        [
            ["python", "examples/exposure_check.py", rel(DATA / EXPOSURE)]
            + ["--photo-size", st.photo, "--json", rel(st.out / "exposure.json")]
        ],
        [st.out / "exposure.json"],
    )
    sec["regions"] = Section(
        "regions",
        "Regions: which exemplar goes where (`--regions`)",
        [
            ["python", "examples/regions_check.py", "scene", "-o", "out/regions"]
            + ["--method", "patch", "--force", "--json", rel(st.out / "regions.json")],
            ["python", "examples/regions_check.py", "scene", "-o", "out/regions_net"]
            + ["--method", "net", "--iterations", "2" if st.quick else "150", "--force"]
            + ["--json", rel(st.out / "regions_net.json")],
        ],
        [st.out / "regions.json", st.out / "regions_net.json"],
    )
    sec["fit"] = Section(
        "fit",
        "Does the fine-tuned network fit its own exemplars?",
        [
            ["python", "examples/experiments/fit_diagnosis.py", "demo", *st.materials(FIT)]
            + ["--steps", it, "--photo-size", "256" if q else "512", "--whole-image"]
            + ["--threads", "2", "--force", "--out", rel(st.out / "fit.jsonl")]
            + ["--markdown", rel(st.out / "fit.md")]
        ],
        [st.out / "fit.jsonl", st.out / "fit.md"],
    )
    return sec


def show(cmd: list[str]) -> str:
    return " ".join(shlex.quote(c) if "*" not in c else c for c in cmd)


def record_path(st: Settings, name: str) -> Path:
    return st.out / "commands" / f"{name}.json"


def recorded_commands(st: Settings, name: str) -> list[list[str]] | None:
    """The commands that produced a section's files (None when not recorded)."""
    path = record_path(st, name)
    if path.exists():
        return json.loads(path.read_text())["commands"]
    legacy = st.out / "commands.json"  # written by earlier versions of this script
    if legacy.exists():
        old = json.loads(legacy.read_text())
        keys = ["prior_ambient", "prior_flash"] if name == "prior" else [name]
        if all(k in old for k in keys):
            return [old[k] for k in keys]
    return None
