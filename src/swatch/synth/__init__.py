"""Procedural SVBRDF materials for pre-training (docs/design.md §5.1).

* :mod:`swatch.synth.noise` — seeded spectral, cellular and Perlin noise;
* :mod:`swatch.synth.procedural` — material families and :func:`generate`;
* :mod:`swatch.synth.mixing` — Perlin masks and pair mixing;
* :mod:`swatch.synth.stats` — map statistics to compare generated and real materials.
"""

from swatch.synth.procedural import FAMILIES, generate, generate_batch, sample_family

__all__ = ["FAMILIES", "generate", "generate_batch", "sample_family"]
