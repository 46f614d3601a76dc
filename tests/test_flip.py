"""LDR-ꟻLIP (flip-evaluator) as rtcompare's third display-space metric."""

import numpy as np
import pytest

from rtcompare import metrics

# Andersson et al., "FLIP: A Difference Evaluator for Alternating Images", HPG 2020
# (Proc. ACM Comput. Graph. Interact. Tech. 3(2)), section 4: colour pipeline constants.
FLIP_QC = 0.7  # exponent on the HyAB distance
FLIP_PC = 0.4  # share of the maximum distance where the mapping's knee is
FLIP_PT = 0.95  # error value at the knee
# Linear sRGB -> XYZ (IEC 61966-2-1, D65) and the D65 white the paper's code uses.
SRGB_TO_XYZ = np.array(
    [[0.4124564, 0.3575761, 0.1804375], [0.2126729, 0.7151522, 0.0721750], [0.0193339, 0.1191920, 0.9503041]]
)
D65 = np.array([0.950428545, 1.0, 1.088900371])


def _srgb_decode(c):
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _hunt_lab(linear_rgb):
    xyz = SRGB_TO_XYZ @ np.asarray(linear_rgb, dtype=np.float64) / D65
    d = 6.0 / 29.0
    f = np.where(xyz > d**3, np.cbrt(xyz), xyz / (3 * d * d) + 4.0 / 29.0)
    L = 116.0 * f[1] - 16.0
    a = 500.0 * (f[0] - f[1])
    b = 200.0 * (f[1] - f[2])
    return np.array([L, 0.01 * L * a, 0.01 * L * b])  # Hunt adjustment: chroma scaled by L/100


def _hyab(p, q):
    return abs(p[0] - q[0]) + np.hypot(p[1] - q[1], p[2] - q[2])


def _flip_of_uniform_images(ref_srgb, test_srgb):
    """ꟻLIP of two uniform images from the paper's formulas (the independent pin).

    On uniform images the CSF prefilter is the identity (normalised kernels on a
    constant field) and the edge and point detectors respond with 0, so the feature
    error is 0 and ꟻLIP = ΔE_c^(1-0) = ΔE_c: the HyAB distance of the Hunt-adjusted
    L*a*b* colours, raised to q_c, mapped by the paper's two-segment curve with
    c_max = HyAB(green, blue)^q_c.
    """
    de = _hyab(_hunt_lab(_srgb_decode(ref_srgb)), _hunt_lab(_srgb_decode(test_srgb))) ** FLIP_QC
    cmax = _hyab(_hunt_lab([0.0, 1.0, 0.0]), _hunt_lab([0.0, 0.0, 1.0])) ** FLIP_QC
    knee = FLIP_PC * cmax
    if de < knee:
        return FLIP_PT / knee * de
    return FLIP_PT + (de - knee) / (cmax - knee) * (1.0 - FLIP_PT)


@pytest.mark.parametrize(
    "ref, test",
    [
        ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)),  # black vs white: above the knee
        ((0.5, 0.5, 0.5), (0.55, 0.5, 0.45)),  # a small warm shift: below the knee
    ],
)
def test_flip_of_uniform_images_matches_the_papers_formulas(ref, test):
    expected = _flip_of_uniform_images(ref, test)
    a = np.broadcast_to(np.asarray(test, np.float32), (32, 32, 3))
    b = np.broadcast_to(np.asarray(ref, np.float32), (32, 32, 3))
    value, fmap = metrics.masked_flip(a, b, data_range=1.0, channel_axis=-1, full=True)
    assert fmap.shape == (32, 32)
    assert value == pytest.approx(expected, abs=1e-3)
    assert np.ptp(fmap) < 1e-5  # uniform in, uniform out


def test_black_vs_white_is_the_pinned_value():
    # _flip_of_uniform_images((0,0,0), (1,1,1)) = 0.96738 (printed to 5 places from the
    # formulas above; flip-evaluator 1.7 gives 0.96739).
    assert _flip_of_uniform_images((0, 0, 0), (1, 1, 1)) == pytest.approx(0.96738, abs=2e-5)
    z = np.zeros((16, 16, 3), np.float32)
    assert metrics.masked_flip(np.ones_like(z), z, data_range=1.0, channel_axis=-1) == pytest.approx(0.96738, abs=1e-4)


def test_identical_images_have_zero_flip_and_noise_raises_it():
    rng = np.random.default_rng(1)
    ref = rng.random((48, 48, 3)).astype(np.float32)
    assert metrics.masked_flip(ref, ref, data_range=1.0, channel_axis=-1) == 0.0
    small = np.clip(ref + 0.02 * rng.standard_normal(ref.shape), 0, 1)
    big = np.clip(ref + 0.2 * rng.standard_normal(ref.shape), 0, 1)
    f_small = metrics.masked_flip(small, ref, data_range=1.0, channel_axis=-1)
    f_big = metrics.masked_flip(big, ref, data_range=1.0, channel_axis=-1)
    assert 0.0 < f_small < f_big <= 1.0


def test_masked_flip_averages_the_map_over_the_mask():
    rng = np.random.default_rng(2)
    ref = rng.random((40, 40, 3)).astype(np.float32)
    img = np.clip(ref + 0.1 * rng.standard_normal(ref.shape), 0, 1)
    mask = np.zeros((40, 40), bool)
    mask[5:20, 10:30] = True
    value, fmap = metrics.masked_flip(img, ref, mask, data_range=1.0, channel_axis=-1, full=True)
    assert value == pytest.approx(float(fmap[mask].mean()), rel=1e-6)
    assert value != pytest.approx(float(fmap.mean()), rel=1e-3)


def test_flip_rejects_linear_scalar_images_and_other_ranges():
    a = np.zeros((16, 16, 1))
    with pytest.raises(metrics.MetricError, match="colour"):
        metrics.masked_flip(a, a, data_range=1.0, channel_axis=None)
    with pytest.raises(metrics.MetricError, match="3-channel"):
        metrics.masked_flip(a, a, data_range=1.0, channel_axis=-1)
    c = np.zeros((16, 16, 3))
    with pytest.raises(metrics.MetricError, match="data_range"):
        metrics.masked_flip(c, c, data_range=255.0, channel_axis=-1)
    with pytest.raises(TypeError):
        metrics.masked_flip(c, c, None, 1.0, -1)
    with pytest.raises(metrics.EmptyMaskError):
        metrics.masked_flip(c, c, np.zeros((16, 16), bool), data_range=1.0, channel_axis=-1)


# --- scoring: display-space effects carry ꟻLIP, linear ones do not -----------------

def _fake_gl_and_refs():
    import scoring_fakes as F
    from rtcompare.color import to_display

    store = F.FakeStore((48, 48))
    refs = {a: store.load("synthetic", a) for a in F.AOVS}
    aovs = {a: r.image.copy() for a, r in refs.items()}
    aovs["display"] = to_display(refs["color"].image)
    aovs["mask"] = refs["shading"].mask.copy()
    return aovs, refs


def test_scores_carry_flip_for_display_effects_only():
    import json

    from rtcompare.effects import EFFECTS
    from rtcompare.scoring import DisplayParams, Score, score_images

    aovs, refs = _fake_gl_and_refs()
    for eff in EFFECTS:
        s = score_images(aovs, refs[eff.ref_aov], eff, DisplayParams(), keep_maps=True)
        if eff.name in ("shading", "direct", "full"):
            assert s.flip == 0.0 and s.maps.flip.shape == (48, 48), eff.name
        else:
            assert s.flip is None and s.maps.flip is None, eff.name
    aovs["shading"] = aovs["shading"] * 0.7
    s = score_images(aovs, refs["shading"], "shading", DisplayParams(), keep_maps=True)
    assert 0.0 < s.flip < 1.0
    assert s.flip == pytest.approx(float(s.maps.flip[s.maps.mask].mean()), rel=1e-6)
    d = json.loads(json.dumps(s.to_dict(), allow_nan=False))
    assert d["flip"] == pytest.approx(s.flip)
    assert Score.from_dict(d).flip == pytest.approx(s.flip)
    # a score written before ꟻLIP existed reads back as None
    del d["flip"]
    assert Score.from_dict(d).flip is None


def test_flip_ignores_differences_outside_the_geometry_mask():
    from rtcompare.scoring import DisplayParams, score_images

    aovs, refs = _fake_gl_and_refs()
    outside = refs["shading"].mask[:, :, 0] < 0.5
    aovs["shading"] = np.where(outside[:, :, None], 1.0 - aovs["shading"], aovs["shading"]).astype(np.float32)
    assert score_images(aovs, refs["shading"], "shading", DisplayParams()).flip == 0.0
