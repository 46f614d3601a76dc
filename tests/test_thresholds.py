"""Thresholds file maths and I/O (pure: no rendering)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from rtcompare import thresholds as th


def m(ssim, psnr, key=("box_on_plane", "shadows", "pcss")):
    return th.Measured(*key, ssim=ssim, psnr=psnr)


def test_derive_subtracts_margins_and_keeps_provenance():
    t = th.derive(m(0.9312, 31.25), margin_ssim=0.005, margin_psnr=0.5, date="2026-12-13", commit="abc")
    assert t.min_ssim == pytest.approx(0.9262)
    assert t.min_psnr == pytest.approx(30.75)
    assert (t.derived_ssim, t.derived_psnr) == (0.9312, 31.25)
    assert (t.date, t.commit) == ("2026-12-13", "abc")


def test_derive_keeps_inf_psnr_and_rejects_negative_margin():
    assert math.isinf(th.derive(m(1.0, math.inf)).min_psnr)
    with pytest.raises(th.ThresholdsError, match="margins"):
        th.derive(m(0.9, 30), margin_ssim=-0.1)


def test_check_reports_each_metric_short_by_how_much():
    table = {("box_on_plane", "shadows", "pcss"): th.derive(m(0.95, 32.0))}
    assert th.check(table, [m(0.95, 32.0)]) == []
    short = th.check(table, [m(0.90, 31.0)])
    assert [s.metric for s in short] == ["ssim", "psnr"]
    assert short[0].by == pytest.approx(0.045)
    assert short[1].by == pytest.approx(0.5)
    # NaN is never good enough; unscored keys are ignored
    assert len(th.check(table, [m(math.nan, 40.0)])) == 1
    assert th.check(table, [m(0.1, 1.0, key=("x", "y", "z"))]) == []


def test_plan_update_lists_raised_lowered_and_new():
    key = ("box_on_plane", "shadows", "pcss")
    table = {key: th.derive(m(0.95, 32.0))}
    plan = th.plan_update(table, [m(0.96, 31.0), m(0.8, 20.0, key=("relief", "ao", "ssao"))])
    moves = {(mv.key, mv.metric): mv for mv in plan.moves}
    assert not moves[(key, "ssim")].lowered and moves[(key, "ssim")].new > moves[(key, "ssim")].old
    assert moves[(key, "psnr")].lowered
    assert moves[(("relief", "ao", "ssao"), "ssim")].old is None
    assert [mv.metric for mv in plan.lowered] == ["psnr"]
    assert "lowered" in plan.lowered[0].describe()


def test_plan_update_unchanged_keeps_old_provenance():
    key = ("a", "b", "c")
    old = th.derive(m(0.9, 30.0, key), date="2020-01-01", commit="old")
    plan = th.plan_update({key: old}, [m(0.9, 30.0, key)], date="2026-12-13", commit="new")
    assert plan.moves == () and plan.thresholds[key].commit == "old"


def test_round_trip_and_strict_parsing(tmp_path):
    table = {
        ("box_on_plane", "shadows", "pcss"): th.derive(m(0.95, 32.0), date="2026-12-13", commit="abc"),
        ("McUsd", "full", "default"): th.derive(m(0.7, math.inf, ("McUsd", "full", "default"))),
    }
    path = tmp_path / "thresholds.toml"
    th.save(table, path)
    assert th.load(path) == table
    assert "Written by `rtcompare thresholds update`" in path.read_text()

    bad = tmp_path / "bad.toml"
    bad.write_text("[a.b.c]\nmin_ssim = 0.9\nmin_psnr = 30\nderived_ssim = 0.91\nderived_psnr = 31\nmin_sssim = 1\n")
    with pytest.raises(th.ThresholdsError, match=r"bad.toml: \[a.b.c\] has unknown key\(s\) min_sssim"):
        th.load(bad)
    bad.write_text("[a.b.c]\nmin_ssim = 0.9\n")
    with pytest.raises(th.ThresholdsError, match="lacks derived_psnr, derived_ssim, min_psnr"):
        th.load(bad)
    bad.write_text("[a.b.c\n")
    with pytest.raises(th.ThresholdsError, match="not valid TOML"):
        th.load(bad)
    assert th.load(tmp_path / "absent.toml") == {}


def test_match_patterns():
    key = ("relief", "ao", "ssao")
    assert th.match(key, "relief") and th.match(key, "relief/ao") and th.match(key, "*/ao/ssao")
    assert not th.match(key, "relief/shadows")
    with pytest.raises(th.ThresholdsError, match="--only"):
        th.match(key, "a//b")


def test_max_flip_is_optional_checked_and_carried_over(tmp_path):
    key = ("box_on_plane", "direct", "pcss")
    plain = th.derive(m(0.95, 32.0, key))
    assert plain.max_flip is None
    # an entry without max_flip is not held to FLIP, whatever the FLIP
    assert th.check({key: plain}, [th.Measured(*key, ssim=0.95, psnr=32.0, flip=0.9)]) == []
    capped = dataclasses.replace(plain, max_flip=0.05)
    assert th.check({key: capped}, [th.Measured(*key, ssim=0.95, psnr=32.0, flip=0.05)]) == []
    short = th.check({key: capped}, [th.Measured(*key, ssim=0.95, psnr=32.0, flip=0.08)])
    assert [(s.metric, round(s.by, 6)) for s in short] == [("flip", 0.03)]
    # a score without FLIP against an entry with max_flip is never good enough
    assert [s.metric for s in th.check({key: capped}, [m(0.95, 32.0, key)])] == ["flip"]
    # update re-derives SSIM / PSNR and keeps max_flip as it was (it is not derived)
    plan = th.plan_update({key: capped}, [th.Measured(*key, ssim=0.97, psnr=33.0, flip=0.01)])
    assert plan.thresholds[key].max_flip == 0.05 and plan.thresholds[key].min_ssim == pytest.approx(0.965)
    assert th.plan_update({key: plain}, [th.Measured(*key, ssim=0.97, psnr=33.0, flip=0.01)]).thresholds[key].max_flip is None
    # file round trip: written only where set
    path = tmp_path / "t.toml"
    other = ("relief", "ao", "ssao")
    th.save({key: capped, other: th.derive(m(0.8, 20.0, other))}, path)
    text = path.read_text()
    assert text.count("max_flip") == 1 and "max_flip = 0.05" in text
    assert th.load(path) == {key: capped, other: th.derive(m(0.8, 20.0, other))}


def test_max_flip_parsing_is_strict(tmp_path):
    head = "min_ssim = 0.9\nmin_psnr = 30\nderived_ssim = 0.91\nderived_psnr = 31\n"
    bad = tmp_path / "bad.toml"
    bad.write_text("[a.ao.c]\n" + head + "max_flip = 0.1\n")
    with pytest.raises(th.ThresholdsError, match=r"\[a.ao.c\] has max_flip, but effect 'ao' is scored in linear space"):
        th.load(bad)
    bad.write_text("[a.full.c]\n" + head + "max_flip = 1.5\n")
    with pytest.raises(th.ThresholdsError, match=r"max_flip must be in \[0, 1\]"):
        th.load(bad)
    bad.write_text("[a.full.c]\n" + head + "max_flip = 0.2\n")
    assert th.load(bad)[("a", "full", "c")].max_flip == 0.2


def test_committed_thresholds_have_no_max_flip_and_round_trip():
    text = th.DEFAULT_PATH.read_text(encoding="utf-8")
    table = th.load()
    assert table and all(t.max_flip is None for t in table.values())
    assert th.dumps(table) == text


def test_a_rescore_one_rounding_step_below_is_neither_lowered_nor_rewritten():
    """Scores re-measured 5e-7 lower (SSIM) or 5e-5 dB lower (PSNR) used to be refused as 'lowered by 0.0000'."""
    key = ("s", "e", "t")
    old = th.derive(th.Measured(*key, ssim=0.9517916, psnr=34.57830), date="2026-12-01", commit="abc")
    plan = th.plan_update({key: old}, [th.Measured(*key, ssim=0.9517911, psnr=34.57825)], date="2026-12-15", commit="def")
    assert plan.moves == () and plan.lowered == ()
    assert plan.thresholds[key] == old  # provenance kept too
    # a real drop of two steps is still a lowering
    plan = th.plan_update({key: old}, [th.Measured(*key, ssim=0.9517896, psnr=34.5780)])
    assert [m.metric for m in plan.lowered] == ["ssim", "psnr"]
    # one metric within a step, the other raised: the raised one moves, the other keeps its old value
    plan = th.plan_update({key: old}, [th.Measured(*key, ssim=0.9517912, psnr=35.0)])
    assert [m.metric for m in plan.moves] == ["psnr"]
    assert plan.thresholds[key].min_ssim == old.min_ssim and plan.thresholds[key].derived_ssim == old.derived_ssim


def test_raise_only_ratchets_up_and_keeps_what_went_down():
    key, other = ("s", "e", "t"), ("s", "e", "u")
    table = {key: th.derive(th.Measured(*key, ssim=0.95, psnr=30.0)), other: th.derive(th.Measured(*other, ssim=0.90, psnr=25.0))}
    scores = [th.Measured(*key, ssim=0.96, psnr=29.0), th.Measured(*other, ssim=0.89, psnr=24.0)]
    assert len(th.plan_update(table, scores).lowered) == 3  # without it: refused
    plan = th.plan_update(table, scores, raise_only=True)
    assert plan.lowered == ()
    assert [(m.key, m.metric) for m in plan.moves] == [(key, "ssim")]
    assert plan.thresholds[key].min_ssim == pytest.approx(0.955) and plan.thresholds[key].min_psnr == table[key].min_psnr
    assert plan.thresholds[other] == table[other]
