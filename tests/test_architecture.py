"""The import rules of docs/architecture.md, read from the source with ``ast``.

Each rule names who may not import what; a violation lists the module, the line and the import.
No module may reach itself through imports, counting those inside functions: a cycle lists its
modules.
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


# The command line's modules of one group of commands each (swatch.cli).
COMMAND_MODULES = (
    "swatch.cli.transfer",
    "swatch.cli.material",
    "swatch.cli.jobs",
    "swatch.cli.evaluation",
    "swatch.cli.training",
    "swatch.cli.web",
)

RULES = (
    Rule(
        "the maths (maps, colour, normal convention, renderer, tiling, shapes) touches no files",
        (
            "swatch.maps",
            "swatch.color",
            "swatch.convention",
            "swatch.render",
            "swatch.tiling",
            "swatch.errors",
            "swatch.shapes",
        ),
        FILE_IO,
    ),
    Rule(
        "readers are the front door and never import the export writers",
        ("swatch.readers",),
        ("swatch.export",),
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
        "a command module shares only the root, the progress display and the options",
        COMMAND_MODULES,
        COMMAND_MODULES,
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
    """``(line, imported name)`` for every import in ``path``, relative ones resolved.

    ``from a.b import c`` gives ``a.b.c``: the module ``a.b.c``, or the name ``c`` in ``a.b``.
    """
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
            # `from swatch import eval` imports the package swatch.eval.
            out += [
                (node.lineno, base if a.name == "*" else f"{base}.{a.name}") for a in node.names
            ]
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


def import_graph(src: Path = SRC) -> dict[str, set[str]]:
    """Each module of the package under ``src`` → the package's modules it imports.

    Every import counts, at the top of the file or inside a function. An imported name that is
    not a module counts as an import of the module holding it (``from swatch.readers import
    reader_for`` imports ``swatch.readers``; ``from swatch.readers import folder`` imports
    ``swatch.readers.folder``).
    """
    files = {module_name(path, src): path for path in sorted(src.rglob("*.py"))}

    def module_of(name: str) -> str | None:
        while name and name not in files:
            name = name.rpartition(".")[0]
        return name or None

    graph = {}
    for module, path in files.items():
        targets = (module_of(name) for _, name in imports(path, src))
        graph[module] = {t for t in targets if t is not None and t != module}
    return graph


def import_cycles(src: Path = SRC) -> list[list[str]]:
    """The groups of modules that import one another in a circle (strongly connected
    components of :func:`import_graph` with more than one module), each sorted."""
    graph = import_graph(src)
    order: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(v: str) -> None:  # Tarjan's algorithm
        order[v] = low[v] = len(order)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in order:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], order[w])
        if low[v] == order[v]:
            group = []
            while not group or group[-1] != v:
                group.append(stack.pop())
            if len(group) > 1:
                cycles.append(sorted(group))

    for v in sorted(graph):
        if v not in order:
            visit(v)
    return sorted(cycles)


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
        ("cli/jobs.py", "from swatch.cli.transfer import transfer\n", "shares only the root"),
        ("convention.py", "from swatch.images import read_image\n", "touches no files"),
        ("readers/folder.py", "from swatch.export.textures import encode\n", "never import"),
        ("readers/gltf.py", "def f():\n    from swatch import export\n", "never import"),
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
        ("cli/evaluation.py", "import typer\nfrom swatch.eval import runner\n"),
        ("cli/transfer.py", "from swatch.cli.root import app\nfrom swatch.cli import progress\n"),
        ("demo.py", "from swatch.eval.metrics import all_metrics\n"),
        ("render/scenes.py", "from swatch.color import linear_to_srgb\nimport torch\n"),
        ("export/manifest.py", "from swatch.readers.names import MANIFEST_NAME\n"),
        ("export/prepare.py", "from swatch.readers.vendor import VendorMaps\n"),
    ]:
        path = tmp_path / "swatch" / module
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(source)
    assert violations(tmp_path) == []


def test_the_package_has_no_import_cycles():
    cycles = import_cycles()
    assert not cycles, "modules that import one another in a circle:\n" + "\n".join(
        " <-> ".join(c) for c in cycles
    )


def _fake_package(root: Path, files: dict[str, str]) -> Path:
    for module, source in files.items():
        path = root / "swatch" / module
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(source)
    return root


def test_a_planted_cycle_fails_the_check(tmp_path):
    """A circle of three, closed by an import inside a function, is found; so is one through a
    package's ``__init__``."""
    src = _fake_package(
        tmp_path,
        {
            "__init__.py": "",
            "a.py": "from swatch import b\n",
            "b.py": "from swatch.c import helper\n",
            "c.py": "def helper():\n    from swatch.a import thing\n",
            "pkg/__init__.py": "from swatch.pkg.inner import run\n",
            "pkg/inner.py": "from swatch.pkg import CONSTANT\n",
            "leaf.py": "from swatch import a\nimport swatch.pkg.inner\n",
        },
    )
    assert import_cycles(src) == [
        ["swatch.a", "swatch.b", "swatch.c"],
        ["swatch.pkg", "swatch.pkg.inner"],
    ]


def test_importing_a_sibling_through_the_package_is_no_cycle(tmp_path):
    src = _fake_package(
        tmp_path,
        {
            "pkg/__init__.py": "from swatch.pkg import one, two\n",
            "pkg/one.py": "from swatch.pkg import two\n",
            "pkg/two.py": "from . import three\n",
            "pkg/three.py": "",
        },
    )
    assert import_cycles(src) == []
