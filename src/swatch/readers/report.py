"""What a reader read from where: one :class:`MapSource` per map and the :class:`MaterialReport`.

Every reader fills a report with the files it used (size, bits, channels, colour space, normal
convention and its measured score), the files it ignored and why, the ambiguity rules it
applied and its warnings (also logged on the ``swatch`` loggers); ``swatch info`` prints
:meth:`MaterialReport.format`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

from swatch.convention import ConventionChoice
from swatch.images.decode import ImageInfo

logger = logging.getLogger(__name__)


@dataclass
class MapSource:
    """Where one map of a material came from.

    Attributes:
        name: ``normal``, ``basecolor``, ``diffuse``, ``specular``, ``roughness`` or ``metallic``.
        file: the source file, or None when a default was used.
        channels: which channel(s) were used (``"RGB"``, ``"gray"``, ``"G"``, ``"mean of RGB"`` ...).
        colorspace: ``"sRGB"`` (decoded) or ``"linear"``; ``"-"`` for defaults.
        size: ``(width, height)`` of the file, None for defaults.
        bits: bits per channel in the file.
        convention: for normals, ``"OpenGL (...)"`` or ``"DirectX (green flipped; ...)"``
            with what decided it and the measured score.
        note: defaults used, channels ignored, ICC profiles ignored ...
        convention_score: for normals, :func:`swatch.convention.normal_convention_score`
            of the file as stored (> 0: OpenGL), None when not measured.
    """

    name: str
    file: Path | None
    channels: str
    colorspace: str
    size: tuple[int, int] | None = None
    bits: int | None = None
    convention: str | None = None
    note: str = ""
    convention_score: float | None = None

    @classmethod
    def of_file(
        cls,
        name: str,
        file: Path,
        channels: str,
        colorspace: str,
        info: ImageInfo,
        note: str = "",
        convention: str | None = None,
    ) -> MapSource:
        """The source of a map read from ``file``, with its size and bits from ``info``."""
        return cls(
            name, file, channels, colorspace, (info.width, info.height), info.bits, convention, note
        )

    @classmethod
    def of_normal(
        cls, file: Path, info: ImageInfo, choice: ConventionChoice, note: str = ""
    ) -> MapSource:
        """The source of a normal map: RGB, linear, the convention chosen and its score."""
        src = cls.of_file("normal", file, "RGB", "linear", info, note, choice.text)
        if choice.evidence is not None:
            src.convention_score = round(choice.evidence.score, 4)
        return src


@dataclass
class MaterialReport:
    """What :func:`swatch.readers.load_material_with_report` read, decided and warned about.

    Attributes:
        path: the material folder (or strip file).
        layout: ``ambientCG``, ``Poly Haven``, ``generic``, ``glTF``, ``swatch`` or
            ``Deschaintre strip`` / ``Deschaintre 2019``.
        model: ``metal-rough`` (converted) or ``diffuse-specular`` (used directly).
        size: ``(width, height)`` of the loaded maps.
        count: number of materials (K for a strip).
        maps: one :class:`MapSource` per map used.
        ignored: ``(file name, reason)`` for every file not used.
        choices: the ambiguity rules applied.
        warnings: everything that may not be what the user expects (also logged).
    """

    path: Path
    layout: str
    model: str
    size: tuple[int, int] = (0, 0)
    count: int = 1
    maps: list[MapSource] = field(default_factory=list)
    ignored: list[tuple[str, str]] = field(default_factory=list)
    choices: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def map(self, name: str) -> MapSource | None:
        """The :class:`MapSource` called ``name``, or None."""
        return next((m for m in self.maps if m.name == name), None)

    def warn(self, message: str) -> None:
        """Record and log a warning: something that may not be what the user expects."""
        self.warnings.append(message)
        logger.warning("%s: %s", self.path, message)

    def choose(self, message: str) -> None:
        """Record and log an ambiguity rule applied."""
        self.choices.append(message)
        logger.info("%s: %s", self.path, message)

    def format(self) -> str:
        """A plain-text table for ``swatch info``."""
        what = f"{self.count} exemplars of " if self.count > 1 else ""
        lines = [
            f"{self.path}",
            f"  layout: {self.layout}   model: {self.model}   size: {what}{self.size[0]}x{self.size[1]}",
            f"  {'map':<10} {'file':<44} {'channels':<22} {'colour':<7} {'size':<10} {'bits':<5} notes",
        ]
        for m in self.maps:
            size = f"{m.size[0]}x{m.size[1]}" if m.size else "-"
            bits = str(m.bits) if m.bits else "-"
            fname = m.file.name if m.file is not None else "(none)"
            notes = "; ".join(x for x in (m.convention, m.note) if x)
            lines.append(
                f"  {m.name:<10} {fname:<44} {m.channels:<22} {m.colorspace:<7} {size:<10} {bits:<5} {notes}".rstrip()
            )
        if self.ignored:
            lines.append("  ignored:")
            lines.extend(f"    {name}: {reason}" for name, reason in self.ignored)
        if self.choices:
            lines.append("  choices:")
            lines.extend(f"    {c}" for c in self.choices)
        if self.warnings:
            lines.append("  warnings:")
            lines.extend(f"    {w}" for w in self.warnings)
        else:
            lines.append("  warnings: none")
        return "\n".join(lines)
