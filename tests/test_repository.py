"""The repository itself: it speaks only of the software, its committed results hold no machine's
absolute paths, and its shipped weights rebuild.

Reads the tracked files through git, so it checks what a clone gets; skips outside a git
checkout (e.g. an installed sdist).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]

# Words about how the project was made rather than what it is: the work periods it was built in,
# the machines it was developed on, development tools' call syntax, and documents that are not
# in the repository. Spelled in pieces so that this file passes its own check.
WORK_PERIOD = "ses" + "sion"
FORBIDDEN_WORDS = (
    WORK_PERIOD,
    "CI" + "-kind",
    "le" + "nt",
    "can_start" + "_another",
    "DESIGN" + " §",
    "notes" + " §",
    "shared" + "/reference",
)
FORBIDDEN = re.compile("|".join(map(re.escape, FORBIDDEN_WORDS)), re.IGNORECASE)
# pytest's fixture scope is the one legitimate use of the first word.
ALLOWED = re.compile(f"""scope=["']{WORK_PERIOD}["']""")


def _tracked() -> list[str]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("needs a git checkout of the repository (git and .git)")
    out = subprocess.run(
        ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True
    ).stdout
    return [p for p in out.decode().split("\0") if p and (ROOT / p).is_file()]


def _text(path: Path) -> str | None:
    data = path.read_bytes()
    if b"\0" in data[:8192]:
        return None  # binary (images, weights)
    return data.decode("utf-8", errors="replace")


def forbidden_lines(root: Path, paths: list[str]) -> list[str]:
    """``path:line: text`` for every line of a text file under ``root`` matching FORBIDDEN."""
    hits = []
    for path in paths:
        text = _text(root / path)
        if text is None:
            continue
        for n, line in enumerate(text.splitlines(), 1):
            if FORBIDDEN.search(ALLOWED.sub("", line)):
                hits.append(f"{path}:{n}: {line.strip()[:100]}")
    return hits


def test_tracked_files_speak_only_of_the_software():
    paths = _tracked()
    names = [p for p in paths if WORK_PERIOD in Path(p).name.lower()]
    assert not names, f"file names that speak of how the project was made: {names}"
    hits = forbidden_lines(ROOT, paths)
    assert not hits, f"{len(hits)} lines speak of how the project was made:\n" + "\n".join(hits)


def test_the_check_can_fail(tmp_path):
    said = f"measured in {WORK_PERIOD} 12 on a {FORBIDDEN_WORDS[2]} GPU"
    fixture = f'@pytest.fixture(scope="{WORK_PERIOD}")'
    (tmp_path / "notes.md").write_text(f"fine\n{said}\n{fixture}\n")
    (tmp_path / "w.bin").write_bytes(b"\0" + WORK_PERIOD.encode())
    assert forbidden_lines(tmp_path, ["notes.md", "w.bin"]) == [f"notes.md:2: {said}"]


# ---------------------------------------------------------------------- committed results
# Where results and weights are committed; their JSON records paths relative to the repository
# (or ``../shared/...`` beside it), never one machine's absolute paths.
RECORDED = ("docs", "weights")
# An absolute path inside a string: POSIX (``/data/x``), home (``~/x``) or a Windows drive.
ABSOLUTE = re.compile(r"(?:^|[\s\"'=(,:;])(?:/[\w.-]+)+/?|(?:^|\s)~/|(?:^|\s)[A-Za-z]:[\\/]")


def _strings(value, where: str):
    """``(key path, string)`` for every string in a JSON value, keys included."""
    if isinstance(value, str):
        yield where, value
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _strings(v, f"{where}[{i}]")
    elif isinstance(value, dict):
        for k, v in value.items():
            yield f"{where}.{k} (key)", k
            yield from _strings(v, f"{where}.{k}")


def absolute_paths(root: Path, paths: list[str]) -> list[str]:
    """``file: key: string`` for every string holding an absolute path in the JSON files of
    :data:`RECORDED` among ``paths``."""
    hits = []
    for path in paths:
        if not path.endswith(".json") or Path(path).parts[0] not in RECORDED:
            continue
        doc = json.loads((root / path).read_text(encoding="utf-8"))
        hits += [f"{path}: {k}: {v[:100]}" for k, v in _strings(doc, "") if ABSOLUTE.search(v)]
    return hits


def test_committed_results_record_no_absolute_paths():
    hits = absolute_paths(ROOT, _tracked())
    assert not hits, f"{len(hits)} absolute paths in committed results:\n" + "\n".join(hits)


def test_the_absolute_path_check_can_fail(tmp_path):
    (tmp_path / "docs" / "results").mkdir(parents=True)
    doc = {
        "materials": ["../shared/data/bark", "runs/x", "/data/run/bark"],
        "cmd": "python -m swatch --json ~/out.json",
        "C:\\results": 1,
        "note": "values (n+1)/2, 1/255, R/G/B",
    }
    (tmp_path / "docs" / "results" / "m.json").write_text(json.dumps(doc))
    (tmp_path / "src.json").write_text(json.dumps(["/data/elsewhere"]))  # not a results folder
    assert absolute_paths(tmp_path, ["docs/results/m.json", "src.json"]) == [
        "docs/results/m.json: .materials[2]: /data/run/bark",
        "docs/results/m.json: .cmd: python -m swatch --json ~/out.json",
        "docs/results/m.json: .C:\\results (key): C:\\results",
    ]


# ---------------------------------------------------------------------- weights rebuild
def _configs() -> dict[str, dict]:
    return {
        p.name: yaml.safe_load(p.read_text()) for p in sorted((ROOT / "configs").glob("*.yaml"))
    }


def _output(cfg: dict) -> str:
    return f"{cfg['output_dir']}/weights.safetensors"


def test_every_init_weights_exists_or_is_another_configs_output():
    configs = _configs()
    outputs = {_output(c): name for name, c in configs.items()}
    for name, cfg in configs.items():
        init = cfg.get("init_weights") or ""
        if not init:
            continue
        assert init != _output(cfg), f"{name} starts from its own output"
        assert (ROOT / init).is_file() or init in outputs, (
            f"{name}: init_weights {init} is neither a file in the repository nor the output of "
            "another config"
        )


@pytest.mark.parametrize("name", ["ambient", "flash"])
def test_shipped_weights_name_a_chain_from_random_initialisation(name):
    side = json.loads((ROOT / "weights" / f"{name}.json").read_text())
    commands = side["rebuild"]["commands"]
    configs = _configs()
    chain = [
        re.search(r"configs/(\S+\.yaml)", c).group(1)
        for c in commands
        if c.startswith("swatch pretrain")
    ]
    assert chain, "no pretrain command in the rebuild chain"
    assert not configs[chain[0]].get("init_weights"), "the chain must start from random init"
    for prev, nxt in zip(chain, chain[1:], strict=False):
        assert configs[nxt]["init_weights"] == _output(configs[prev]), (prev, nxt)
    last = configs[chain[-1]]
    assert last["output_dir"] == side["pretrain_config"]["output_dir"]
    assert f"{last['output_dir']}/weights.safetensors" in commands[-1]
    assert f"weights/{name}.safetensors" in commands[-1]
