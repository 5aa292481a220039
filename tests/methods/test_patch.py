import pytest
import torch

from swatch.errors import ParameterError
from swatch.eval.baselines import mean_material
from swatch.maps import Svbrdf
from swatch.methods.lookup import nearest_colour_lookup
from swatch.methods.patch import PatchConfig, fit_light, patch_transfer
from swatch.methods.patch.light import ambient_radiance
from swatch.render.lights import PointLight
from swatch.render.scenes import INPUT_LIGHT_INTENSITY, render_input
from swatch.synth.procedural import generate

# Small, quick settings: the tests check behaviour, not the shipped defaults' speed.
FAST = {"library_size": 20_000, "windows": 2}


def _material(seed: int, roughness: float, specular: float, h: int, w: int) -> Svbrdf:
    """Procedural normals and albedo with a known roughness and specular level."""
    m = generate(seed, size=(h, w))
    m.roughness = (roughness + 0.05 * (m.roughness - m.roughness.mean())).clamp(0, 1)
    m.specular = torch.full_like(m.specular, specular)
    return m


@pytest.fixture(scope="module")
def two_materials():
    """A photo whose left half is a shiny smooth material and right half a rough matte one,
    rendered from known maps, and one exemplar of each cut from elsewhere on the surfaces."""
    shiny = _material(3, roughness=0.25, specular=0.5, h=64, w=160)
    matte = _material(11, roughness=0.85, specular=0.03, h=64, w=160)
    gt = Svbrdf.cat([shiny.crop(0, 0, 64, 64), matte.crop(0, 0, 64, 64)])
    gt = Svbrdf(*(torch.cat([t[0:1], t[1:2]], dim=3) for _, t in gt.items()))
    light = PointLight(
        torch.tensor([[[0.4, 0.3, 2.0]]]), torch.full((1, 1, 1), INPUT_LIGHT_INTENSITY)
    )
    photo = render_input(gt, torch.Generator().manual_seed(0), light=light)
    exemplars = [shiny.crop(0, 96, 64, 64).clone(), matte.crop(0, 96, 64, 64).clone()]
    return gt, photo, exemplars


def _region_errors(pred: Svbrdf, gt: Svbrdf) -> dict[str, float]:
    """Per-pixel roughness and specular RMSE in each half, averaged over the two halves."""
    out = {}
    for name in ("roughness", "specular"):
        p, t = getattr(pred, name), getattr(gt, name)
        halves = [
            (p[..., s] - t[..., s]).pow(2).mean().sqrt() for s in (slice(0, 64), slice(64, None))
        ]
        out[name] = float(sum(halves)) / 2
    return out


def test_patch_recovers_each_regions_roughness_and_specular(two_materials, single_thread):
    gt, photo, exemplars = two_materials
    pred = patch_transfer(photo, exemplars, PatchConfig(**FAST))
    patch = _region_errors(pred, gt)
    mean = _region_errors(mean_material(exemplars, gt.height, gt.width), gt)
    lookup = _region_errors(nearest_colour_lookup(photo, exemplars), gt)
    for name in ("roughness", "specular"):
        assert patch[name] < 0.5 * mean[name], (name, patch, mean)
        assert patch[name] < 0.85 * lookup[name], (name, patch, lookup)
    # and per pixel: the smooth region is smooth, the rough region rough
    assert float(pred.roughness[..., :64].mean()) < 0.45 < float(pred.roughness[..., 64:].mean())


def test_output_shapes_and_ranges(two_materials, single_thread):
    gt, photo, exemplars = two_materials
    info: dict = {}
    pred = patch_transfer(photo[..., :40, :72], exemplars, PatchConfig(**FAST), info=info)
    assert (pred.batch, pred.height, pred.width) == (1, 40, 72)
    pred.validate()
    for name in ("diffuse", "roughness", "specular"):
        t = getattr(pred, name)
        assert float(t.min()) >= 0 and float(t.max()) <= 1
    assert info["index"] in ("faiss", "kdtree")
    assert len(info["fitted_light"]["position"]) == 3


def test_same_seed_same_maps_and_other_seed_runs(two_materials, single_thread):
    gt, photo, exemplars = two_materials
    cfg = PatchConfig(**{**FAST, "library_size": 3000})  # subsampled: the seed matters
    a = patch_transfer(photo, exemplars, cfg)
    b = patch_transfer(photo, exemplars, cfg)
    for (_, x), (_, y) in zip(a.items(), b.items(), strict=True):
        assert torch.equal(x, y)
    c = patch_transfer(photo, exemplars, PatchConfig(**{**FAST, "library_size": 3000, "seed": 1}))
    assert not torch.equal(a.diffuse, c.diffuse)


def test_kdtree_index_and_guessed_lights(two_materials, single_thread):
    gt, photo, exemplars = two_materials
    info: dict = {}
    cfg = PatchConfig(index="kdtree", lights="guess", library_size=5000)
    pred = patch_transfer(photo[..., :32, :48], exemplars, cfg, info=info)
    assert info["index"] == "kdtree" and "fitted_light" not in info
    assert (pred.height, pred.width) == (32, 48)


def test_progress_reaches_its_total(two_materials, single_thread):
    gt, photo, exemplars = two_materials
    calls = []
    patch_transfer(
        photo[..., :32, :32],
        exemplars,
        PatchConfig(**FAST),
        on_progress=lambda d, t: calls.append((d, t)),
    )
    done = [d for d, _ in calls]
    assert done == sorted(done) and calls[-1][0] == calls[-1][1]


def test_fit_light_finds_the_side_the_light_is_on():
    m = _material(5, roughness=0.5, specular=0.04, h=96, w=96)
    for x, y in ((0.9, 0.0), (-0.9, 0.0), (0.0, 0.9), (0.0, -0.9)):
        light = PointLight(
            torch.tensor([[[x, y, 2.0]]]), torch.full((1, 1, 1), INPUT_LIGHT_INTENSITY)
        )
        photo = render_input(m, None, light=light, noise=False)
        pos = fit_light(photo, [m]).position
        assert pos[0] * x + pos[1] * y > 0.5, (x, y, pos)


def _lit(m: Svbrdf) -> torch.Tensor:
    light = PointLight(
        torch.tensor([[[0.3, 0.2, 2.0]]]), torch.full((1, 1, 1), INPUT_LIGHT_INTENSITY)
    )
    return render_input(m, None, light=light, noise=False)


def test_fit_light_finds_the_lights_colour_gradient_and_fill():
    m = _material(5, roughness=0.5, specular=0.04, h=96, w=128)
    plain = fit_light(_lit(m), [m])
    assert max(abs(v) for v in plain.white_balance) < 0.05, plain
    assert max(abs(v) for v in plain.gradient) < 0.1, plain
    # A warm lamp: red × 1.35, blue × 0.7.
    gains = torch.tensor([1.35, 1.0, 0.7]).view(1, 3, 1, 1)
    warm = fit_light((_lit(m) * gains).clamp(0, 1), [m])
    expected = torch.log(gains.flatten())
    expected = expected - expected.mean()
    assert torch.allclose(torch.tensor(warm.white_balance), expected, atol=0.05), warm
    # Light falling off to the right, × exp(−0.6 x) in plane units: a point light alone
    # explains part of it (and the gradient trades off against its position), the gradient
    # the rest.
    x = torch.linspace(-1, 1, 128).view(1, 1, 1, -1)
    falling = _lit(m) * torch.exp(-0.6 * x)
    with_gradient = fit_light(falling, [m])
    without = fit_light(falling, [m], gradient=False)
    assert with_gradient.gradient[0] < -0.2, with_gradient
    assert with_gradient.residual < 0.7 * without.residual, (with_gradient, without)
    assert plain.residual < 0.1, plain
    # A sky besides the lamp.

    filled = fit_light((_lit(m) + ambient_radiance(m, 1.0)).clamp(0, 1), [m])
    assert filled.ambient >= 0.5 > plain.ambient, (filled, plain)


def test_patch_maps_do_not_depend_on_the_photos_exposure(two_materials, single_thread):
    """The fitted exposure is applied once: a darker photo of the same wall gives the same
    maps."""
    gt, photo, exemplars = two_materials
    cfg = PatchConfig(**FAST)
    a = patch_transfer(photo, exemplars, cfg)
    b = patch_transfer(photo * 0.6, exemplars, cfg)
    for name in ("roughness", "specular", "diffuse"):
        assert float((getattr(a, name) - getattr(b, name)).abs().mean()) < 0.02, name


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("patch_size", 4),
        ("patch_size", 1),
        ("pca_dims", 0),
        ("pca_dims", 1000),
        ("level_weight", -1.0),
        ("coherence", float("nan")),
        ("lights", "sun"),
        ("windows", 0),
        ("query_stride", 0),
        ("propagation_passes", -1),
        ("candidates", 0),
        ("exemplar_scale", 0.0),
        ("vote_size", 9),
        ("vote_size", 2),
        ("library_size", 0),
        ("index", "annoy"),
        ("probes", 0),
        ("kdtree_eps", -1.0),
        ("shrink", ("gloss",)),
        ("shrink", "roughness"),
    ],
)
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(ParameterError, match=field) as caught:
        PatchConfig(**{field: value})
    assert caught.value.parameter == field


def test_bad_inputs_name_the_parameter():
    m = generate(1, size=32)
    with pytest.raises(ValueError, match="photo"):
        patch_transfer(torch.rand(3, 16, 16), [m])
    with pytest.raises(ValueError, match="exemplars"):
        patch_transfer(torch.rand(1, 3, 16, 16), [])
    with pytest.raises(ValueError, match=r"exemplars\[0\].*patch_size"):
        patch_transfer(torch.rand(1, 3, 16, 16), [m.crop(0, 0, 5, 5)])
    with pytest.raises(ValueError, match="patch_size"):
        patch_transfer(torch.rand(1, 3, 16, 16), [m], PatchConfig(patch_size=6))


def test_large_exemplars_get_fewer_places_on_the_plane(monkeypatch):
    import swatch.methods.patch.library as library

    m = generate(2, size=32)
    cfg = PatchConfig(windows=3)
    assert len(library._views((128, 128), m, cfg, [0.0, 0.0, 2.0])) == 9
    monkeypatch.setattr(library, "MAX_LIBRARY_ENTRIES", 4 * 32 * 32)
    assert len(library._views((128, 128), m, cfg, [0.0, 0.0, 2.0])) == 4
    assert len(library._views((128, 128), m, cfg, [0.0, 0.0, 2.0], n_exemplars=4)) == 1


def test_bands_match_the_whole_photo_read_at_once(two_materials, single_thread, monkeypatch):
    """A photo matched in many bands gives the maps of one band within a level away from the
    band seams (matches propagate in scan order, so a band's start shows a little)."""
    import swatch.methods.patch.engine as engine

    gt, photo, exemplars = two_materials
    tall = torch.cat([photo, photo.flip(2), photo], 2)  # 192 × 128
    cfg = PatchConfig(**FAST)
    whole = patch_transfer(tall, exemplars, cfg)
    monkeypatch.setattr(engine, "BAND_PIXELS", 40 * tall.shape[3])  # bands of 40 rows
    monkeypatch.setattr(engine, "MARGIN", 16)
    banded = patch_transfer(tall, exemplars, cfg)
    assert engine.band_rows(192, 128, cfg.query_stride) == 64
    diff = (whole.diffuse - banded.diffuse).abs()
    away = torch.ones(192, dtype=torch.bool)
    for seam in (64, 128):
        away[seam - 8 : seam + 8] = False
    assert float(diff[..., away, :].pow(2).mean().sqrt()) < 1 / 255
    assert float(diff.pow(2).mean().sqrt()) < 2 / 255
    assert float(diff.pow(2).mean()) > 0  # the monkeypatch took: there were seams


def test_regions_constrain_what_each_pixel_copies(two_materials, single_thread):
    gt, photo, exemplars = two_materials
    allowed = torch.full((64, 128), 1, dtype=torch.int8)
    allowed[:, :64] = 0  # the left (shiny) half may copy only exemplar 0
    info: dict = {}
    pred = patch_transfer(
        photo, exemplars[::-1], PatchConfig(**FAST), info=info, allowed=1 - allowed
    )
    source = info["source_exemplar"][0, 0]
    assert torch.equal(source, (1 - allowed).long())
    # against the exemplars' order: forcing the wrong exemplar on each half shows in the maps
    wrong = patch_transfer(photo, exemplars, PatchConfig(**FAST), allowed=1 - allowed)
    assert float(pred.roughness[..., :64].mean()) < float(wrong.roughness[..., :64].mean())


def test_close_up_exemplars_are_matched_at_the_photo_scale(two_materials, single_thread):
    from swatch.methods.patch.library import scaled

    gt, photo, exemplars = two_materials
    close = [scaled(e, 2.0) for e in exemplars]  # 2x close-ups: 128 px for 64
    info: dict = {}
    fixed = patch_transfer(photo, close, PatchConfig(**FAST, exemplar_scale=0.5), info=info)
    assert info["exemplar_scales"] == [0.5, 0.5]
    unscaled = patch_transfer(photo, close, PatchConfig(**FAST))
    same = patch_transfer(photo, exemplars, PatchConfig(**FAST))
    err = {
        k: _region_errors(v, gt)["roughness"]
        for k, v in (("fixed", fixed), ("unscaled", unscaled), ("same", same))
    }
    assert err["fixed"] < 1.5 * err["same"], err


def test_auto_scale_finds_close_ups_and_keeps_same_scale_exemplars(two_materials, single_thread):
    """``exemplar_scale=None``: the shiny exemplar (the one the photo's textured pixels match)
    is found at 1 as given and at 0.5 as a 2× close-up; the matte one, matched too rarely to
    tell, stays at 1."""
    from swatch.methods.patch.library import scaled

    _, photo, exemplars = two_materials
    found = {}
    for zoom in (1.0, 2.0):
        info: dict = {}
        close = [scaled(e, zoom) for e in exemplars]
        patch_transfer(photo, close, PatchConfig(**FAST, exemplar_scale=None), info=info)
        found[zoom] = info["exemplar_scales"]
    assert found == {1.0: [1.0, 1.0], 2.0: [0.5, 1.0]}, (found, info["scale_votes"])


def test_maps_do_not_depend_on_the_number_of_threads(two_materials, single_thread):
    """The nearest-neighbour field starts and propagates in parallel runs of rows; each run
    reads its neighbours' rows as the pass began, so the maps are the same on any core count."""
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("numba has a single thread here")
    _, photo, exemplars = two_materials
    tall = torch.cat([photo, photo.flip(2), photo], 2)  # 192 rows: several propagation runs
    cfg = PatchConfig(**FAST)
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = patch_transfer(tall, exemplars, cfg)
        numba.set_num_threads(2)
        two = patch_transfer(tall, exemplars, cfg)
    finally:
        numba.set_num_threads(before)
    for name, t in one.items():
        assert torch.equal(t, getattr(two, name)), name


def test_soft_region_edges_blend_the_exemplars_in_proportion(two_materials, single_thread):
    from swatch.regions import Regions, allowed_exemplars

    gt, photo, exemplars = two_materials
    # Exemplar 0 on the left, exemplar 1 on the right, a 48-px linear edge between them.
    share = ((88 - torch.arange(128, dtype=torch.float32)) / 48).clamp(0, 1)
    w0 = share.view(1, 1, 1, 128).expand(1, 1, 64, 128)
    regions = Regions(torch.cat([w0, 1 - w0], 1).contiguous(), ["test"])
    allowed = allowed_exemplars(regions)
    info: dict = {}
    pred = patch_transfer(photo, exemplars, PatchConfig(**FAST), info=info, allowed=allowed)
    source = info["source_exemplar"][0, 0]
    assert torch.equal(source, allowed.long())  # every pixel matched within its share
    # In every 4-column block, exemplar 0 is copied by as many pixels as its share.
    copied = (source == 0).float().mean(0).view(32, 4).mean(1)
    assert (copied - share.view(32, 4).mean(1)).abs().max() <= 0.07
    # The maps blend: roughness along the edge lies between the two sides' and rises with it.
    rough = pred.roughness[0, 0].mean(0).view(16, 8).mean(1)
    left, right = float(rough[:4].mean()), float(rough[-4:].mean())
    middle = float(rough[7:9].mean())
    assert left + 0.2 * (right - left) < middle < right - 0.2 * (right - left)
