"""The effects table and how techniques map to settings."""

import pytest

from rtcompare import effects
from rtcompare.effects import EFFECTS, EffectError, get_effect
from rtcompare.settings import RenderSettings


def test_table_matches_design():
    rows = {e.name: (e.gl_aov, e.ref_aov, e.mask, e.space, e.channels) for e in EFFECTS}
    assert rows == {
        "shading": ("shading", "shading", "geometry", "display", 3),
        "shadows": ("visibility", "visibility", "geometry_lit", "linear", 1),
        "direct": ("direct", "direct", "geometry", "display", 3),
        "ao": ("ao", "ao", "geometry", "linear", 1),
        "full": ("display", "color", "all", "display", 3),
    }
    assert [e.name for e in EFFECTS] == ["shading", "shadows", "direct", "ao", "full"]
    assert get_effect("full").gl_is_display and not get_effect("direct").gl_is_display


def test_techniques_per_effect():
    names = {e.name: e.technique_names for e in EFFECTS}
    assert names["shadows"] == ("none", "hard", "pcf", "pcss", "pcss_contact", "raytraced")
    assert names["ao"] == ("none", "ssao", "ssao_blur", "gtao")
    assert names["direct"] == ("default", "none", "hard", "pcf", "pcss", "pcss_contact", "raytraced", "blinn_phong", "ggx")
    assert names["full"] == ("default", "none", "hard", "pcf", "pcss", "pcss_contact", "raytraced", "blinn_phong", "ggx")
    assert names["shading"] == ("default", "blinn_phong", "ggx")


def test_pcss_contact_is_pcss_with_its_contact_rays():
    profile = RenderSettings().replace(**{"shadows.technique": "hard", "pcss.filter_taps": 8})
    s = get_effect("shadows").settings_for("pcss_contact", profile)
    assert s.shadows.technique == "pcss" and s.pcss.contact_rays > 0 and s.pcss.filter_taps == 8
    assert get_effect("shadows").settings_for("pcss", profile).pcss.contact_rays == 0  # plain PCSS marches none
    # the row's denser blocker search; plain PCSS keeps the profile's
    from rtcompare.effects import CONTACT_BLOCKER_TAPS

    assert s.pcss.blocker_taps == CONTACT_BLOCKER_TAPS > profile.pcss.blocker_taps
    assert get_effect("shadows").settings_for("pcss", profile).pcss.blocker_taps == profile.pcss.blocker_taps


def test_technique_settings_change_only_their_key():
    profile = RenderSettings().replace(**{"shadows.technique": "hard", "ao.technique": "ssao", "pcss.filter_taps": 8})
    for t in ("none", "hard", "pcf", "pcss"):
        s = get_effect("shadows").settings_for(t, profile)
        assert s.shadows.technique == t
        assert s.ao.technique == "ssao"  # the profile's AO stays
        assert s.pcss.filter_taps == 8
    for t in ("none", "ssao", "ssao_blur", "gtao"):
        s = get_effect("ao").settings_for(t, profile)
        assert s.ao.technique == t
        assert s.shadows.technique == "hard"  # shadows at the profile's setting
    assert get_effect("direct").settings_for("default", profile) is profile
    assert get_effect("full").settings_for("pcf", profile).shadows.technique == "pcf"
    for effect in ("shading", "direct", "full"):
        for model in ("blinn_phong", "ggx"):
            s = get_effect(effect).settings_for(model, profile)
            assert s.shading.model == model
            assert s.shadows.technique == "hard" and s.ao.technique == "ssao"  # the profile's


def test_unknown_names_list_the_valid_ones():
    with pytest.raises(EffectError, match="shading, shadows, direct, ao, full"):
        get_effect("sss")
    with pytest.raises(EffectError, match="none, hard, pcf, pcss"):
        get_effect("shadows").technique("vsm")


def test_aov_lists():
    assert effects.reference_aovs() == ("shading", "visibility", "direct", "ao", "color")
    assert set(effects.gl_aovs()) == {"shading", "visibility", "direct", "ao", "display", "mask"}


def test_effects_are_frozen():
    e = get_effect("ao")
    with pytest.raises(AttributeError):
        e.mask = "all"  # type: ignore[misc]
    assert hash(e) == hash(get_effect("ao"))
