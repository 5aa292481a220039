"""Regions: which exemplar goes where (masks in) and which one swatch chose (masks out).

Each module does one job:

* :mod:`swatch.regions.masks`: a regions image or per-exemplar masks (and the palette they
  are painted in) read into :class:`~swatch.regions.masks.Regions`;
* :mod:`swatch.regions.constraint`: what each pixel may copy and each region's maps moved to
  its exemplar's statistics (:class:`~swatch.regions.constraint.RegionConfig`);
* :mod:`swatch.regions.assignment`: which exemplar swatch chose where, and ``assignment.png``,
  ``confidence.png`` and ``legend.png``.

The names the pipeline and the API pages use are re-exported here
(``from swatch.regions import RegionConfig, Regions``).
"""

from swatch.regions.assignment import (
    appearance_source,
    apply_user_regions,
    area_fractions,
    encode_assignment,
    encode_legend,
    source_shares,
    vote_assignment,
    write_region_outputs,
)
from swatch.regions.constraint import (
    RegionConfig,
    allowed_exemplars,
    feather,
    match_region_statistics,
)
from swatch.regions.masks import (
    FREE,
    NAMES,
    PALETTE,
    Regions,
    hex_colour,
    load_regions,
    palette_text,
    regions_from_image,
    regions_from_masks,
)

__all__ = [
    "FREE",
    "NAMES",
    "PALETTE",
    "RegionConfig",
    "Regions",
    "allowed_exemplars",
    "appearance_source",
    "apply_user_regions",
    "area_fractions",
    "encode_assignment",
    "encode_legend",
    "feather",
    "hex_colour",
    "load_regions",
    "match_region_statistics",
    "palette_text",
    "regions_from_image",
    "regions_from_masks",
    "source_shares",
    "vote_assignment",
    "write_region_outputs",
]
