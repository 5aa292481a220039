"""The import rules of docs/architecture.md, read from the source with ``ast``.

Each rule names who may not import what; a violation lists the module, the line and the import.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

# Modules and packages that read or write files (and the libraries that do).
FILE_IO = (
    "swatch.images",
    "swatch.materials",
    "swatch.outputs",
    "swatch.readers",
    "swatch.export",
    "PIL",
    "imageio",
    "tifffile",
    "imagecodecs",
    "OpenEXR",
    "safetensors",
)


@dataclass(frozen=True)
class Rule:
    """Modules matching ``who`` (and not ``allowed``) may not import anything in ``banned``."""

    name: str
    who: tuple[str, ...]
    banned: tuple[str, ...]
    allowed: tuple[str, ...] = ()

    def applies_to(self, module: str) -> bool:
        return _within(module, self.who) and not _within(module, self.allowed)


RULES = (
    Rule(
        "the maths (maps, colour, renderer, tiling) touches no files",
        ("swatch.maps", "swatch.color", "swatch.render", "swatch.tiling", "swatch.errors"),
        FILE_IO,
    ),
    Rule(
        "the network knows no renderer, training or evaluation",
        ("swatch.net",),
        (
            "swatch.render",
            "swatch.train",
            "swatch.eval",
            "swatch.export",
            "swatch.pipeline",
        ),
    ),  # fmt: skip
    Rule(
        "only the command line speaks to the terminal",
        ("swatch",),
        ("typer", "rich", "click"),
        allowed=("swatch.cli", "swatch.__main__"),
    ),
    Rule(
        "the product does not lean on the evaluation",
        ("swatch",),
        ("swatch.eval",),
        # The demo scores itself against its known truth; the CLI runs `swatch evaluate`.
        allowed=("swatch.eval", "swatch.cli", "swatch.demo"),
    ),
    Rule(
        "nothing below the command line imports it",
        ("swatch",),
        ("swatch.cli",),
        # `swatch app`'s worker process runs command lines, as `python -m swatch` does.
        allowed=("swatch.cli", "swatch.__main__", "swatch.app.worker"),
    ),
    Rule(
        "the package does not import the repository's scripts",
        ("swatch",),
        ("tools", "benchmarks", "examples", "tests"),
    ),
)


def _within(module: str, prefixes: tuple[str, ...]) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


def module_name(path: Path, src: Path = SRC) -> str:
    parts = list(path.relative_to(src).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imports(path: Path, src: Path = SRC) -> list[tuple[int, str]]:
    """``(line, imported module)`` for every import in ``path``, relative ones resolved."""
    out = []
    package = module_name(path, src).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package[: len(package) - node.level + 1] + ([base] if base else []))
            out.append((node.lineno, base))
            # `from swatch import eval` imports the package swatch.eval.
            out += [(node.lineno, f"{base}.{a.name}") for a in node.names]
    return out


def violations(src: Path = SRC, rules: tuple[Rule, ...] = RULES) -> list[str]:
    found = []
    for path in sorted(src.rglob("*.py")):
        module = module_name(path, src)
        for rule in rules:
            if not rule.applies_to(module):
                continue
            seen = set()  # one finding per import statement and rule
            for line, name in imports(path, src):
                if line not in seen and _within(name, rule.banned):
                    seen.add(line)
                    found.append(f"{path.relative_to(src)}:{line}: imports {name} ({rule.name})")
    return found


def test_the_package_keeps_its_import_rules():
    bad = violations()
    assert not bad, "import rules of docs/architecture.md broken:\n" + "\n".join(bad)


@pytest.mark.parametrize(
    ("module", "source", "rule"),
    [
        ("render/shade.py", "from swatch.images import read_image\n", "touches no files"),
        ("render/shade.py", "from PIL import Image\n", "touches no files"),
        ("net/unet.py", "from swatch.render import scenes\n", "knows no renderer"),
        ("pipeline.py", "import rich.progress\n", "speaks to the terminal"),
        (
            "pipeline.py",
            "from swatch.eval.baselines import mean_material\n",
            "lean on the evaluation",
        ),
        ("pipeline.py", "from swatch import eval\n", "lean on the evaluation"),
        ("train/loop.py", "from ..cli import main\n", "imports it"),
        ("eval/prior.py", "from tools.prior_report import main\n", "repository's scripts"),
    ],
)
def test_a_deliberate_violation_fails_the_check(tmp_path, module, source, rule):
    path = tmp_path / "swatch" / module
    path.parent.mkdir(parents=True)
    path.write_text(source)
    bad = violations(tmp_path)
    assert len(bad) == 1 and rule in bad[0] and module in bad[0], bad


def test_allowed_imports_pass(tmp_path):
    for module, source in [
        ("cli.py", "import typer\nfrom swatch.eval import runner\n"),
        ("demo.py", "from swatch.eval.metrics import all_metrics\n"),
        ("render/scenes.py", "from swatch.color import linear_to_srgb\nimport torch\n"),
    ]:
        path = tmp_path / "swatch" / module
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(source)
    assert violations(tmp_path) == []
