"""The patch method as the pipeline runs it (``--method patch``, the default)."""

from __future__ import annotations

import time

import numpy as np
import torch

from swatch.errors import SwatchError
from swatch.methods.base import MethodOutput, TransferMethod, register
from swatch.methods.patch.config import PatchConfig
from swatch.methods.patch.engine import PatchMatcher


@register
class PatchMethod(TransferMethod):
    """Patch-based image analogy, banded (any photo size) and constrained by regions.

    Settings (``options.settings``): ``patch_config``.
    """

    name = "patch"
    streams = True
    constrains_regions = True

    @property
    def config(self) -> PatchConfig:
        return self.options.settings.get("patch_config") or PatchConfig()

    def _matcher(self, rows, hw, allowed) -> PatchMatcher:
        exemplars = [e.to("cpu", torch.float32) for e in self.exemplars]
        try:
            return PatchMatcher(exemplars, rows, hw, self.config, allowed)
        except ValueError as e:  # e.g. an exemplar smaller than the patch
            raise SwatchError(f"patch method: {e}") from None

    def _record(self, m: PatchMatcher, info: dict, timings: dict, t: float) -> None:
        info["patch"] = {**self.config.to_dict(), **m.info()}
        timings["patch_s"] = time.perf_counter() - t

    def run(self, photo, info, timings, allowed=None) -> MethodOutput:
        t = time.perf_counter()
        photo = photo.float().cpu().clamp(0, 1)

        def rows(index: np.ndarray) -> torch.Tensor:
            return photo[:, :, torch.from_numpy(index)]

        labels = None if allowed is None else np.ascontiguousarray(allowed.numpy(), np.int8)
        m = self._matcher(rows, tuple(photo.shape[-2:]), labels)
        maps, sources = [], []
        for _, block, source, _ in m.bands(self.options.on_progress):
            maps.append(block)
            sources.append(source)
        x = torch.from_numpy(np.concatenate(maps, 1)).unsqueeze(0)
        from swatch.maps import Svbrdf

        svbrdf = Svbrdf(x[:, 0:3], x[:, 3:6], x[:, 6:7], x[:, 7:10])
        source = torch.from_numpy(np.concatenate(sources).astype(np.int64))[None, None]
        self._record(m, info, timings, t)
        return MethodOutput(svbrdf=svbrdf, source=source, constrained=allowed is not None)

    def run_streamed(
        self, source, gain: float, info: dict, timings: dict, allowed=None
    ) -> MethodOutput:
        def read(index: np.ndarray) -> torch.Tensor:
            return (source.rows(index) * gain).clamp(0, 1)

        t = time.perf_counter()
        labels = None if allowed is None else np.ascontiguousarray(allowed.numpy(), np.int8)
        m = self._matcher(read, (source.height, source.width), labels)
        self._record(m, info, timings, t)

        def rows(progress=None):
            t = time.perf_counter()
            for y0, block, _, _ in m.bands(progress or self.options.on_progress):
                yield y0, block
            info["patch"]["stage_s"] = dict(m.timings)
            timings["patch_s"] += time.perf_counter() - t

        return MethodOutput(rows=rows, constrained=allowed is not None)
