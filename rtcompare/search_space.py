"""Search spaces of the tuner, declared beside the settings they search.

One table, :data:`SEARCH_SPACES`, maps an (effect, technique) study to the
:class:`Param` ranges ``rtcompare tune`` searches; the tuner, ``rtcompare tune
--help`` (:func:`space_table`) and the README read it. Each range brackets the
default (so a study can always return to it) and stays inside what
:mod:`rtcompare.settings` validates.

Settings that define the *reference's* quantity are never tunable
(:data:`NOT_TUNABLE`): ``ao.radius`` is the length of the reference's occlusion
rays, so "tuning" it would change the question, not the answer. Display
settings (exposure, transfer, gamma) and the ambient source are not searched
either: they transform both sides of a comparison (or the scene's lighting),
not the technique.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from .effects import get_effect
from .errors import RtcompareError
from .settings import RenderSettings

FLOAT = "float"
INT = "int"
CATEGORICAL = "categorical"


class SearchSpaceError(RtcompareError):
    """No search space for an (effect, technique), or a parameter that does not fit it."""


@dataclass(frozen=True)
class Param:
    """One searched setting.

    Attributes
    ----------
    key : str
        Dotted settings key (``"pcss.filter_taps"``).
    kind : {"float", "int", "categorical"}
    low, high : float
        Inclusive range (float and int).
    log : bool
        Sample on a log scale (sizes, counts, radii spanning decades).
    choices : tuple
        The values of a categorical parameter (booleans included).
    step : int
        Step of an int parameter (``noise_size`` 1, taps 1).
    """

    key: str
    kind: str
    low: float = 0.0
    high: float = 1.0
    log: bool = False
    choices: tuple[Any, ...] = ()
    step: int = 1

    def suggest(self, trial: Any) -> Any:
        """Ask an Optuna trial for this parameter's value."""
        if self.kind == FLOAT:
            return trial.suggest_float(self.key, self.low, self.high, log=self.log)
        if self.kind == INT:
            return trial.suggest_int(self.key, int(self.low), int(self.high), log=self.log, step=self.step)
        return trial.suggest_categorical(self.key, list(self.choices))

    def contains(self, value: Any) -> bool:
        """True when ``value`` lies in the range (or among the choices)."""
        if self.kind == CATEGORICAL:
            return value in self.choices
        return self.low <= value <= self.high

    def describe(self) -> str:
        """``[0.25, 4] log`` / ``{true, false}`` for the table."""
        if self.kind == CATEGORICAL:
            return "{" + ", ".join(_fmt(c) for c in self.choices) + "}"
        scale = " log" if self.log else ""
        return f"[{_fmt(self.low)}, {_fmt(self.high)}] {self.kind}{scale}"


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and v.is_integer():
        return str(int(v))
    return str(v)


def _f(key: str, low: float, high: float, log: bool = False) -> Param:
    return Param(key, FLOAT, low, high, log)


def _i(key: str, low: int, high: int, log: bool = False) -> Param:
    return Param(key, INT, low, high, log)


def _c(key: str, *choices: Any) -> Param:
    return Param(key, CATEGORICAL, choices=tuple(choices))


_BIASES = (
    _f("shadows.depth_bias", 0.0, 4.0),
    _f("shadows.slope_bias", 0.0, 6.0),
    _f("shadows.normal_offset", 0.0, 4.0),
)
_DENOISE = (
    _i("shadows.denoise_radius", 0, 6),
    _f("shadows.denoise_depth_sigma", 0.005, 0.5, log=True),
)

#: (effect, technique) -> the parameters a study of it searches.
SEARCH_SPACES: dict[tuple[str, str], tuple[Param, ...]] = {
    ("shadows", "pcss"): (
        _i("pcss.blocker_taps", 4, 64, log=True),
        _i("pcss.filter_taps", 8, 96, log=True),
        _f("pcss.light_size_scale", 0.25, 4.0, log=True),
        # Disjoint ranges: pcss.max_radius > pcss.min_radius always holds.
        _f("pcss.min_radius", 0.0, 4.0),
        _f("pcss.max_radius", 8.0, 128.0, log=True),
        *_BIASES[:2],
        _f("pcss.normal_offset", 0.0, 4.0),  # shadows.normal_offset is hard's and pcf's
        _f("pcss.max_slope", 1.0, 50.0, log=True),  # shadows.max_slope likewise
        _i("pcss.contact_rays", 0, 8),
        _f("pcss.contact_length", 0.1, 2.0, log=True),
        *_DENOISE,
        _f("shadows.denoise_sharp_pixels", 0.0, 6.0),  # read by PCSS only
    ),
    ("shadows", "pcf"): (
        _f("pcf.radius", 0.5, 16.0, log=True),
        _i("pcf.taps", 4, 64, log=True),
        *_BIASES,
        *_DENOISE,
    ),
    ("shadows", "raytraced"): (
        # more rays cost lighting time in proportion (0.75 s at 32, 1.5 s at 64 on
        # box_on_plane at 512² on llvmpipe): a study weighs them against the denoiser
        _i("raytraced.rays", 8, 128, log=True),
        _i("raytraced.denoise_radius", 0, 4),
        _f("raytraced.offset", 1e-6, 1e-3, log=True),
        _f("shadows.denoise_depth_sigma", 0.005, 0.5, log=True),
    ),
    ("shadows", "hard"): (
        *_BIASES,
        _c("shadows.resolution", 512, 1024, 2048),
    ),
    ("ao", "ssao"): (
        _i("ao.raw_samples", 16, 192, log=True),
        _i("ao.steps", 1, 8),
        _f("ao.bias", 0.0, 0.05),
        _f("ao.thickness", 0.0, 1.0),
        _c("ao.ssao_downsample", 2, 1),
    ),
    ("ao", "ssao_blur"): (
        _i("ao.samples", 8, 64, log=True),
        _i("ao.steps", 1, 8),
        _f("ao.bias", 0.0, 0.05),
        _f("ao.thickness", 0.0, 1.0),  # 0 = ao.radius / 2 (the default)
        _i("ao.blur_radius", 0, 6),
        _f("ao.blur_depth_sigma", 0.005, 0.5, log=True),
        _i("ao.noise_size", 2, 8),
        _c("ao.ssao_downsample", 2, 1),
    ),
    ("shading", "default"): (
        # The exponent mapping n = 2/α² − 2 is clamped to [exponent_min, exponent_max]
        # after α = max(roughness, roughness_floor)²: these three shape it.
        _f("shading.exponent_min", 1.0, 16.0, log=True),
        _f("shading.exponent_max", 256.0, 65536.0, log=True),
        _f("shading.roughness_floor", 0.0, 0.3),
        _c("shading.light_size_widening", True, False),
        _c("shading.fresnel", True, False),
    ),
}

#: Settings no study may search, and why.
NOT_TUNABLE: dict[str, str] = {
    "ao.radius": "defines the reference's quantity (the length of its occlusion rays); a different radius is a different reference",
    "shading.exposure": "display transform, applied to both sides of every comparison",
    "shading.transfer": "display transform, applied to both sides of every comparison",
    "shading.gamma": "display transform, applied to both sides of every comparison",
    "shading.ambient": "selects the scene's lighting (DomeLight or a constant), not the technique",
    "shading.ambient_color": "selects the scene's lighting, not the technique",
    "supersample": "the references sample pixel centres; supersampling changes the quantity compared",
}


def studies() -> tuple[tuple[str, str], ...]:
    """Every (effect, technique) that has a search space, in table order."""
    return tuple(SEARCH_SPACES)


def space_for(effect: str, technique: str) -> tuple[Param, ...]:
    """The parameters of the (effect, technique) study.

    Raises
    ------
    SearchSpaceError
        No study is declared for the pair (the message lists those that are).
    """
    try:
        return SEARCH_SPACES[(effect, technique)]
    except KeyError:
        have = ", ".join(f"{e}/{t}" for e, t in SEARCH_SPACES)
        raise SearchSpaceError(f"--effect {effect} --technique {technique}: no search space (tunable: {have})") from None


def check_space(params: tuple[Param, ...]) -> None:
    """Every key exists in :class:`RenderSettings`, none is in :data:`NOT_TUNABLE`, the default lies in range.

    Raises
    ------
    SearchSpaceError
        Naming the key.
    """
    defaults = RenderSettings()
    flat = flatten(defaults)
    for p in params:
        if p.key in NOT_TUNABLE:
            raise SearchSpaceError(f"{p.key}: not tunable ({NOT_TUNABLE[p.key]})")
        if p.key not in flat:
            raise SearchSpaceError(f"{p.key}: no such setting")
        if p.kind != CATEGORICAL and not (p.low < p.high and math.isfinite(p.low) and math.isfinite(p.high)):
            raise SearchSpaceError(f"{p.key}: empty range [{p.low}, {p.high}]")
        if p.log and p.low <= 0:
            raise SearchSpaceError(f"{p.key}: a log range must start above 0")


def flatten(settings: RenderSettings) -> dict[str, Any]:
    """Dotted key -> value of every setting (``{"pcss.filter_taps": 32, ..., "supersample": 1}``)."""
    out: dict[str, Any] = {}
    for group, values in settings.to_dict().items():
        if isinstance(values, dict):
            out.update({f"{group}.{k}": v for k, v in values.items()})
        else:
            out[group] = values
    return out


def base_values(params: tuple[Param, ...], settings: RenderSettings) -> dict[str, Any]:
    """The values ``settings`` has for ``params``, clipped into each range (the study's first trial)."""
    flat = flatten(settings)
    out = {}
    for p in params:
        v = flat[p.key]
        if p.kind == CATEGORICAL:
            out[p.key] = v if v in p.choices else p.choices[0]
        else:
            v = min(max(v, p.low), p.high)
            out[p.key] = int(round(v)) if p.kind == INT else float(v)
    return out


def space_table(effect: str | None = None, technique: str | None = None) -> str:
    """The search spaces as plain text (``rtcompare tune --help``, the README)."""
    lines = []
    for (e, t), params in SEARCH_SPACES.items():
        if (effect and e != effect) or (technique and t != technique):
            continue
        lines.append(f"{e}/{t}:")
        defaults = flatten(RenderSettings())
        for p in params:
            lines.append(f"  {p.key:30s} {p.describe():28s} default {_fmt(defaults[p.key])}")
    lines.append("not tunable:")
    for k, why in NOT_TUNABLE.items():
        lines.append(f"  {k:30s} {why}")
    return "\n".join(lines)


# pcss_contact: the PCSS space with the contact rays' and the horizon's own knobs, less
# the keys the row sets (contact rays, horizon steps, blocker taps: rtcompare.effects),
# which would override every trial's values
_CONTACT_ROW = {k for k, _ in get_effect("shadows").technique("pcss_contact").changes}
SEARCH_SPACES[("shadows", "pcss_contact")] = tuple(p for p in SEARCH_SPACES[("shadows", "pcss")] if p.key not in _CONTACT_ROW) + (
    _i("pcss.contact_steps", 4, 16),
    _f("pcss.contact_thickness", 0.01, 0.2, log=True),
    _f("pcss.horizon_length", 0.05, 0.5, log=True),
    _f("pcss.horizon_incidence", 60.0, 85.0),
)
