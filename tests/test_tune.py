"""``rtcompare tune``: search spaces, storage, the study end to end, and two workers on one study.

The end-to-end tests build 32² references of box_on_plane (and distant_sun as the hold-out)
into a temporary store, never the committed ones, and run a handful of trials.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from rtcompare.cli import main
from rtcompare.errors import RtcompareError
from rtcompare.search_space import (
    CATEGORICAL,
    NOT_TUNABLE,
    SEARCH_SPACES,
    SearchSpaceError,
    base_values,
    check_space,
    flatten,
    space_for,
    space_table,
)
from rtcompare.settings import RenderSettings
from rtcompare import tune

REPO = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------- search spaces


def test_every_space_names_real_settings_with_the_default_in_range():
    defaults = flatten(RenderSettings())
    for (effect, technique), params in SEARCH_SPACES.items():
        check_space(params)
        base = RenderSettings()
        from rtcompare.effects import get_effect

        get_effect(effect).technique(technique)  # the study's technique exists
        for p in params:
            assert p.contains(defaults[p.key]), f"{effect}/{technique}: default of {p.key} outside {p.describe()}"
        # the first trial of a study is the defaults themselves
        assert base.replace(**base_values(params, base)) == base
        # a key the technique row sets would override every trial's value
        row = dict(get_effect(effect).technique(technique).changes)
        assert not row.keys() & {p.key for p in params}, f"{effect}/{technique}: the row sets {row.keys() & {p.key for p in params}}"


def test_the_issue_s_parameters_are_searched_and_the_reference_quantity_is_not():
    keys = {e + "/" + t: {p.key for p in ps} for (e, t), ps in SEARCH_SPACES.items()}
    assert {"pcss.blocker_taps", "pcss.filter_taps", "pcss.light_size_scale", "pcss.min_radius", "pcss.max_radius",
            "shadows.depth_bias", "shadows.slope_bias", "shadows.denoise_radius", "shadows.denoise_depth_sigma"} <= keys["shadows/pcss"]
    assert {"pcf.radius", "pcf.taps", "shadows.depth_bias"} <= keys["shadows/pcf"]
    assert {"shadows.resolution", "shadows.depth_bias"} <= keys["shadows/hard"]
    assert {"ao.samples", "ao.steps", "ao.bias", "ao.thickness", "ao.blur_radius", "ao.blur_depth_sigma", "ao.noise_size"} <= keys["ao/ssao_blur"]
    assert {"shading.exponent_min", "shading.exponent_max", "shading.roughness_floor", "shading.light_size_widening"} <= keys["shading/default"]
    assert all("ao.radius" not in ks for ks in keys.values())
    assert "ao.radius" in NOT_TUNABLE and "reference" in NOT_TUNABLE["ao.radius"]
    table = space_table()
    assert "ao.radius" in table and "pcss.filter_taps" in table and "[8, 96] int log" in table


def test_an_untunable_key_in_a_space_is_refused():
    from rtcompare.search_space import Param

    with pytest.raises(SearchSpaceError, match="ao.radius: not tunable"):
        check_space((Param("ao.radius", "float", 0.1, 1.0),))
    with pytest.raises(SearchSpaceError, match="ao.nonsense: no such setting"):
        check_space((Param("ao.nonsense", "float", 0.1, 1.0),))
    with pytest.raises(SearchSpaceError, match="no search space"):
        space_for("full", "pcss")


def test_suggested_values_always_make_valid_settings():
    optuna = pytest.importorskip("optuna")
    for (effect, technique), params in SEARCH_SPACES.items():
        study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=1), direction="maximize")
        for _ in range(30):
            t = study.ask()
            values = {p.key: p.suggest(t) for p in params}
            s = RenderSettings().replace(**values)  # SettingsError would fail the test
            for p in params:
                assert p.contains(values[p.key])
                if p.kind == CATEGORICAL:
                    assert values[p.key] in p.choices
            study.tell(t, 0.0)
            assert s.pcss.max_radius > s.pcss.min_radius


# --------------------------------------------------------------------------- pure parts


def test_overfitting_is_a_hold_out_drop():
    base_t = {"a": {"ssim": 0.90, "psnr": 20.0}}
    best_t = {"a": {"ssim": 0.95, "psnr": 21.0}}
    base_h = {"h": {"ssim": 0.93, "psnr": 22.0}, "k": {"ssim": 0.80, "psnr": 18.0}}
    best_h = {"h": {"ssim": 0.91, "psnr": 22.5}, "k": {"ssim": 0.81, "psnr": 18.1}}
    w = tune.overfit_warnings(base_t, best_t, base_h, best_h, ("ssim",))
    assert len(w) == 1 and "hold-out h" in w[0] and "0.9300 -> 0.9100" in w[0]
    assert tune.overfit_warnings(base_t, best_t, base_h, {"h": {"ssim": 0.94, "psnr": 22}, "k": {"ssim": 0.8, "psnr": 18}}, ("ssim",)) == []
    both = tune.overfit_warnings(base_t, best_t, base_h, best_h, ("ssim", "psnr"))
    assert len(both) == 1  # PSNR rose on both hold-out scenes
    assert not tune.beats_everywhere(base_t | base_h, best_t | best_h, ("ssim",))
    assert tune.beats_everywhere(base_t | {"k": base_h["k"]}, best_t | {"k": best_h["k"]}, ("ssim", "psnr"))


def test_trials_are_split_over_workers_without_loss():
    assert tune._split(7, 2) == [4, 3] and sum(tune._split(60, 7)) == 60 and tune._split(2, 2) == [1, 1]


def test_profile_text_loads_back_as_the_tuned_settings():
    s = RenderSettings().replace(**{"pcss.filter_taps": 48, "shadows.depth_bias": 0.5, "shading.fresnel": False})
    summary = {"effect": "shadows", "technique": "pcss", "metric": "ssim", "resolution": 256, "seed": 0, "scenes": ["a"],
               "holdout": [], "trials_total": 3, "best": {"trial": 2},
               "tuned": {"mean_tuning": {"ssim": 0.9, "psnr": 20.0}}, "defaults": {"mean_tuning": {"ssim": 0.8, "psnr": 19.0}}}
    text = tune.profile_text(s, summary)
    data = tomllib.loads(text)
    assert data["pcss"] == {"filter_taps": 48} and data["shadows"]["technique"] == "pcss"
    assert RenderSettings.from_dict(data) == s
    assert text.startswith("# rtcompare tune --effect shadows --technique pcss")


def test_two_objective_best_is_on_the_pareto_front():
    optuna = pytest.importorskip("optuna")
    study = optuna.create_study(directions=["maximize", "maximize"])
    for v in ([0.9, 20.0], [0.8, 30.0], [0.85, 26.0], [0.7, 19.0]):
        t = study.ask()
        study.tell(t, v)
    best = tune.best_trial(study, ("ssim", "psnr"))
    assert best.number in {t.number for t in study.best_trials}
    assert best.values == [0.85, 26.0]  # the knee: 0.5 + 0.6 of the front's ranges


def test_storage_urls(tmp_path):
    with pytest.raises(tune.TuneError, match="--storage 'not a url'"):
        tune.make_storage("not a url")
    with pytest.raises(tune.TuneError, match="--storage.*folder .* does not exist"):
        tune.make_storage(f"sqlite:///{tmp_path}/nowhere/x.db")
    with pytest.raises(tune.TuneError, match="--storage.*no database driver"):
        tune.make_storage("nosuchdb://u:secret@host/db")
    with pytest.raises(tune.TuneError, match="in-memory"):
        tune.make_storage("sqlite://")
    assert tune.make_storage(f"sqlite:///{tmp_path}/s.db") is not None
    assert tune.make_storage(f"journal:{tmp_path}/s.journal") is not None
    assert "secret" not in tune._redact("postgresql://u:secret@host/db")
    assert tune.default_storage("profiles/pcss.toml") == "journal:profiles/pcss.journal"


def test_the_cache_is_outside_the_repository(monkeypatch, tmp_path):
    monkeypatch.delenv("RTCOMPARE_TUNE_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert tune.default_cache_root(256) == tmp_path / "rtcompare" / "references-256"
    monkeypatch.setenv("RTCOMPARE_TUNE_CACHE", str(tmp_path / "c"))
    assert tune.reference_store(128).root == tmp_path / "c" / "references-128"
    assert tune.reference_store(512).root.resolve() == (REPO / "references").resolve()  # the committed ones


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--effect", "bogus", "--technique", "pcss"], "--effect: unknown effect 'bogus'"),
        (["--effect", "shadows", "--technique", "vsm"], "--technique: effect 'shadows' has no technique 'vsm'"),
        (["--effect", "full", "--technique", "pcss"], "no search space"),
        (["--effect", "shadows", "--technique", "pcss", "--trials", "0"], "--trials 0: must be >= 1"),
        (["--effect", "shadows", "--technique", "pcss", "--workers", "0"], "--workers 0"),
        (["--effect", "shadows", "--technique", "pcss", "--metric", "lpips"], "--metric 'lpips'"),
        (["--effect", "shadows", "--technique", "pcss", "--resolution", "8"], "--resolution 8"),
        (["--effect", "shadows", "--technique", "pcss", "--storage", "::nope"], "--storage '::nope'"),
        (["--effect", "shadows", "--technique", "pcss", "--scenes", " , "], "--scenes: give at least one scene"),
    ],
)
def test_bad_options_are_one_line_errors(tmp_path, capsys, args, needle):
    argv = ["tune", "--scenes", "box_on_plane", "--out", str(tmp_path / "t.toml"), *args]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rtcompare: error: ") and needle in err[0], err
    assert list(tmp_path.iterdir()) == []


def test_tune_help_lists_the_spaces(capsys):
    with pytest.raises(SystemExit):
        main(["tune", "--help"])
    out = capsys.readouterr().out
    assert "shadows/pcss:" in out and "ao.radius" in out and "--holdout" in out and "postgresql://" in out


# --------------------------------------------------------------------------- GL and Mitsuba


@pytest.mark.gl
def test_switching_off_unused_passes_leaves_the_effect_s_aov_bit_identical():
    from rtcompare.gl import Renderer
    from rtcompare.scene import load_scene

    scene = load_scene("box_on_plane")
    full = RenderSettings()
    aov = {"shadows": "visibility", "ao": "ao", "shading": "shading"}
    with Renderer(scene) as r:
        for effect, name in aov.items():
            a = r.render(full, 64, 64).aovs[name]
            b = r.render(tune.render_settings(effect, full), 64, 64).aovs[name]
            np.testing.assert_array_equal(a, b, err_msg=f"{effect}: {name} changed when unused passes were switched off")
    assert tune.render_settings("shadows", full).ao.technique == "none"


def _tune_args(tmp_path: Path, *more: str) -> list[str]:
    return ["tune", "--effect", "shadows", "--technique", "pcss", "--scenes", "box_on_plane", "--resolution", "32",
            "--references", str(tmp_path / "refs32"), "--quiet", *more]


@pytest.mark.gl
@pytest.mark.mitsuba
@pytest.mark.slow
def test_tune_end_to_end_writes_a_profile_the_other_commands_accept(tmp_path, capsys):
    out = tmp_path / "prof" / "pcss.toml"
    assert main(_tune_args(tmp_path, "--holdout", "distant_sun", "--trials", "5", "--out", str(out))) == 0
    captured = capsys.readouterr()
    # 32² references were built on demand into the given store, not into references/
    for scene in ("box_on_plane", "distant_sun"):
        man = json.loads((tmp_path / "refs32" / scene / "manifest.json").read_text())
        assert man["aovs"]["visibility"]["key"]["resolution"] == [32, 32]
    assert "built the 32² reference" in captured.err
    assert "trials/s" in captured.out.splitlines()[-1]
    summary = json.loads(out.with_suffix(".json").read_text())
    assert summary["trials_total"] == 5 and summary["scenes"] == ["box_on_plane"] and summary["holdout"] == ["distant_sun"]
    for part in ("tuning", "holdout"):
        for which in ("defaults", "tuned"):
            assert set(summary[which][part]) == set(summary[part if part == "holdout" else "scenes"])
    # trial 0 is the defaults, so the best can never be below them on the tuning scenes
    assert summary["tuned"]["mean_tuning"]["ssim"] >= summary["defaults"]["mean_tuning"]["ssim"]
    # the profile holds the best trial's values rounded to 4 digits: its score is the trial's within rounding
    assert summary["best"]["values"][0] == pytest.approx(summary["tuned"]["mean_tuning"]["ssim"], abs=2e-3)
    verdict = "beats the defaults on every scene" if summary["beats_defaults_everywhere"] else "does not beat the defaults on: "
    assert verdict in captured.out
    for p in summary["plots"]:
        assert (out.parent / p).is_file() and (out.parent / p).read_bytes()[:4] == b"\x89PNG"
    settings = RenderSettings.load(out)
    assert settings.shadows.technique == "pcss"
    # the profile is accepted by score
    assert main(["score", "box_on_plane", "--effect", "shadows", "--technique", "pcss", "--profile", str(out), "--json"]) == 0
    # running again resumes the same study from its journal, reusing the references
    assert main(_tune_args(tmp_path, "--trials", "2", "--out", str(out))) == 0
    again = capsys.readouterr()
    assert "resuming study" in again.err and "built the" not in again.err
    assert json.loads(out.with_suffix(".json").read_text())["trials_total"] == 7


def _trials(storage: str, study: str) -> list:
    import optuna

    return optuna.load_study(study_name=study, storage=tune.make_storage(storage)).get_trials()


def _assert_no_trial_lost_or_duplicated(trials, expected: int) -> set[str]:
    import optuna

    assert len(trials) == expected
    assert sorted(t.number for t in trials) == list(range(expected))
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)
    assert len({t._trial_id for t in trials}) == expected
    return {t.user_attrs["worker"].rsplit(":", 1)[0] for t in trials}


@pytest.mark.gl
@pytest.mark.mitsuba
def test_two_worker_processes_share_one_local_study(tmp_path, capsys):
    """--workers 2 on one journal file: both contribute, the count is the sum, none lost or duplicated."""
    out = tmp_path / "w.toml"
    storage = f"journal:{tmp_path / 'w.journal'}"
    assert main(_tune_args(tmp_path, "--trials", "6", "--workers", "2", "--storage", storage, "--study", "two", "--out", str(out))) == 0
    workers = _assert_no_trial_lost_or_duplicated(_trials(storage, "two"), 6)
    assert len(workers) == 2, workers  # two processes, each with its own trials
    assert json.loads(out.with_suffix(".json").read_text())["trials_run"] == 6


@pytest.mark.gl
@pytest.mark.mitsuba
@pytest.mark.slow
def test_two_separate_commands_on_one_sqlite_study(tmp_path):
    """Two ``rtcompare tune`` commands at once (as on two machines) on one SQLite study: 3 + 4 trials."""
    storage = f"sqlite:///{tmp_path / 's.db'}"
    # build the references once, so that the two commands race only on the study
    assert main(_tune_args(tmp_path, "--trials", "1", "--storage", storage, "--study", "warm", "--out", str(tmp_path / "warm.toml"))) == 0
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    procs = [
        subprocess.Popen([sys.executable, "-m", "rtcompare", *_tune_args(tmp_path, "--trials", str(n), "--seed", str(i), "--storage", storage,
                          "--study", "shared", "--out", str(tmp_path / f"m{i}.toml"))], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for i, n in enumerate((3, 4))
    ]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    workers = _assert_no_trial_lost_or_duplicated(_trials(storage, "shared"), 7)
    assert len(workers) == 2


def test_params_are_rounded_to_four_significant_digits():
    r = tune.round_params({"a": 0.0089194165, "b": 20554.012, "c": 43, "d": True, "e": 0.0, "f": 2.719518})
    assert r == {"a": 0.008919, "b": 20550.0, "c": 43, "d": True, "e": 0.0, "f": 2.72}


@pytest.mark.gl
@pytest.mark.mitsuba
@pytest.mark.slow
def test_two_objectives_list_the_pareto_front_and_plot_it(tmp_path, capsys):
    out = tmp_path / "both.toml"
    assert main(_tune_args(tmp_path, "--metric", "both", "--trials", "5", "--timeout", "600", "--out", str(out))) == 0
    text = capsys.readouterr().out
    assert "Pareto front (mean over the tuning scenes):" in text
    summary = json.loads(out.with_suffix(".json").read_text())
    assert summary["objectives"] == ["ssim", "psnr"] and summary["pareto"]
    front = {t["trial"] for t in summary["pareto"]}
    assert summary["best"]["trial"] in front
    for t in summary["pareto"]:  # no front member is dominated by another
        assert not any(o["values"][0] >= t["values"][0] and o["values"][1] >= t["values"][1] and o["values"] != t["values"] for o in summary["pareto"])
    assert Path(f"{out.with_suffix('')}.pareto.png").is_file()


_POP_WORKER = """
import sys, time
import optuna
from rtcompare import tune
optuna.logging.set_verbosity(optuna.logging.ERROR)
study = optuna.load_study(study_name="q", storage=tune.make_storage(sys.argv[1]))
start = float(sys.argv[2])
while time.time() < start:
    pass
popped = []
while (tid := study._pop_waiting_trial_id()) is not None:
    popped.append(tid)
print(" ".join(map(str, popped)))
"""


def test_sqlite_storage_hands_each_queued_trial_to_one_process_only(tmp_path):
    """Four processes pop 40 queued trials from one SQLite study at the same instant: each trial once.

    Without BEGIN IMMEDIATE this popped 47-52 trials (7-12 twice) in five of five runs here.
    """
    import time

    import optuna

    url = f"sqlite:///{tmp_path / 'q.db'}"
    study = optuna.create_study(study_name="q", storage=tune.make_storage(url))
    for i in range(40):
        study.enqueue_trial({"x": i})
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    start = time.time() + 4.0  # all four imported and waiting before the first pop
    procs = [subprocess.Popen([sys.executable, "-c", _POP_WORKER, url, str(start)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(4)]
    popped = []
    for p in procs:
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
        popped += [int(t) for t in out.split()]
    assert len(popped) == 40 and len(set(popped)) == 40


def test_of_two_commands_on_a_new_study_only_the_creator_queues_the_defaults(tmp_path):
    config = tune.TuneConfig(effect="shadows", technique="pcss", scenes=("box_on_plane",), storage=f"sqlite:///{tmp_path / 'c.db'}", study="c")
    first, created_first = tune.open_study(config)
    second, created_second = tune.open_study(config)
    assert (created_first, created_second) == (True, False)
    assert second.study_name == first.study_name
