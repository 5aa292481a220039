"""The patch method's compiled search and its feature transform, against plain references."""

import numpy as np
import pytest
import torch

from swatch.methods.patch import PatchConfig
from swatch.methods.patch.library import fit_features

kernels = pytest.importorskip("swatch.methods.patch.kernels")


def _clustered(n: int, d: int, centres: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    c = rng.normal(size=(centres, d)).astype(np.float32) * 3
    return (c[rng.integers(0, centres, n)] + rng.normal(size=(n, d))).astype(np.float32)


def _lists(data: np.ndarray, centroids: np.ndarray):
    """The inverted lists as :class:`Index` stores them."""
    ct = np.ascontiguousarray(centroids.T)
    lists = kernels.nearest_lists(data, ct, 1)[:, 0]
    order = np.argsort(lists, kind="stable")
    offsets = np.concatenate([[0], np.cumsum(np.bincount(lists, minlength=len(centroids)))])
    ids = np.arange(len(data), dtype=np.int64)[order] + 1000  # entries are library ids
    return ct, offsets.astype(np.int64), np.ascontiguousarray(data[order].T), ids, lists


def _sq(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return ((a[:, None, :].astype(np.float64) - b[None].astype(np.float64)) ** 2).sum(-1)


def test_nearest_lists_are_the_nearest_centroids():
    x = _clustered(300, 19, 6, 0)
    c = _clustered(40, 19, 6, 1)
    got = kernels.nearest_lists(x, np.ascontiguousarray(c.T), 3)
    want = np.argsort(_sq(x, c), 1, kind="stable")[:, :3]
    assert got.shape == (300, 3)
    assert (got == want).mean() > 0.99  # float32 against float64: rare near-ties may swap


def test_all_lists_probed_is_the_exact_search():
    data = _clustered(2000, 19, 8, 2)
    x = _clustered(257, 19, 8, 3)
    centroids = data[::97][:16]
    ct, offsets, dt, ids, _ = _lists(data, centroids)
    d, e = kernels.search_lists(x, ct, offsets, dt, ids, probes=16, k=5)
    exact = _sq(x, data)
    want = np.argsort(exact, 1, kind="stable")[:, :5] + 1000
    assert (e == want).mean() > 0.99
    np.testing.assert_allclose(d, np.sort(exact, 1)[:, :5], rtol=1e-4, atol=1e-4)
    assert (np.diff(d, axis=1) >= 0).all()


def test_few_probes_search_only_the_nearest_lists():
    data = _clustered(3000, 19, 10, 4)
    x = _clustered(200, 19, 10, 5)
    centroids = data[::151][:20]
    ct, offsets, dt, ids, lists = _lists(data, centroids)
    d, e = kernels.search_lists(x, ct, offsets, dt, ids, probes=3, k=4)
    probed = kernels.nearest_lists(x, ct, 3)
    exact = _sq(x, data)
    for q in range(len(x)):
        allowed = np.isin(lists, probed[q])
        dist = np.where(allowed, exact[q], np.inf)
        want = np.argsort(dist, kind="stable")[:4]
        assert np.isin(e[q] - 1000, np.flatnonzero(allowed)).all()
        np.testing.assert_allclose(d[q], dist[want], rtol=1e-4, atol=1e-4)


def test_a_list_shorter_than_k_leaves_missing_entries():
    data = _clustered(6, 4, 2, 6)
    ct, offsets, dt, ids, _ = _lists(data, data[:2])
    d, e = kernels.search_lists(data[:3], ct, offsets, dt, ids, probes=2, k=8)
    assert (e[:, 6:] == -1).all() and np.isinf(d[:, 6:]).all()
    assert (e[:, :6] >= 1000).all()


def test_index_returns_faiss_neighbours():
    faiss = pytest.importorskip("faiss")
    from swatch.methods.patch.library import Index

    data = _clustered(20_000, 19, 30, 7)
    x = _clustered(3000, 19, 30, 8)
    lib = type("Lib", (), {"features": data})()
    cfg = PatchConfig(library_size=20_000, probes=3)
    index = Index(lib, cfg, torch.Generator().manual_seed(0))
    d, e = index.query(x, 6)
    ivf = faiss.IndexIVFFlat(faiss.IndexFlatL2(19), 19, index.centroids_t.shape[1])
    ivf.quantizer.add(np.ascontiguousarray(index.centroids_t.T))
    ivf.is_trained = True
    ivf.add(data)
    ivf.nprobe = 3
    fd, fe = ivf.search(x, 6)
    assert (e == fe).mean() > 0.99
    np.testing.assert_allclose(d, fd, rtol=1e-4, atol=1e-4)


def test_features_ignore_a_constant_log_offset_but_the_level():
    g = torch.Generator().manual_seed(0)
    logs = [torch.rand(1, 3, 40, 40, generator=g).log()]
    cfg = PatchConfig(level_weight=2.0)
    feat = fit_features(logs, cfg, level_ref=0.5, generator=g)
    x = torch.rand(1, 3, 20, 24, generator=g).log()
    a, b = feat(x), feat(x + 0.3)
    assert a.shape == (14, 18, cfg.pca_dims + 1)
    torch.testing.assert_close(a[..., :-1], b[..., :-1], atol=1e-4, rtol=0)
    torch.testing.assert_close(
        b[..., -1] - a[..., -1], torch.full((14, 18), 0.6), atol=1e-4, rtol=0
    )
