"""The table of effects: what is compared with what, under which mask.

An :class:`Effect` pairs a GL AOV with a reference AOV, a mask and the space
the comparison runs in, and lists the techniques that change it. Each
:class:`Technique` is a set of settings changes applied on top of the user's
profile (the defaults unless ``--profile`` says otherwise), so that "pcss"
means the profile with ``shadows.technique = "pcss"`` and everything else as
the profile has it.

============  ==========  ===================  ===========================  ==========
effect        GL AOV      reference AOV        mask                         space
============  ==========  ===================  ===========================  ==========
shading       shading     shading              geometry                     display
shadows       visibility  visibility           geometry ∧ lit               linear
direct        direct      direct               geometry                     display
ao            ao          ao                   geometry                     linear
full          display     color                all pixels                   display
============  ==========  ===================  ===========================  ==========

*geometry* is the reference's coverage mask ∧ the GL mask; *lit* is the
reference's "unshadowed irradiance > ε" mask (visibility is undefined where no
light arrives). *display* means both sides go through
:func:`rtcompare.color.to_display` with the scene camera's exposure plus the
profile's ``shading.exposure`` (the GL ``display`` AOV already is display values);
*linear* compares the scalar AOV as it is (data range 1).

This table is the one place the scorer, the report, the threshold tests and the
tuner read; adding a technique here adds it everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .errors import RtcompareError
from .settings import AO_TECHNIQUES, SHADING_MODELS, SHADOW_TECHNIQUES, RenderSettings

MASK_GEOMETRY = "geometry"
MASK_GEOMETRY_LIT = "geometry_lit"
MASK_ALL = "all"
MASKS = (MASK_GEOMETRY, MASK_GEOMETRY_LIT, MASK_ALL)

SPACE_DISPLAY = "display"
SPACE_LINEAR = "linear"


class EffectError(RtcompareError):
    """An unknown effect or technique name."""


@dataclass(frozen=True)
class Technique:
    """One way of rendering an effect: settings changes on top of a profile.

    Attributes
    ----------
    name : str
        Short name used on the command line, in thresholds and in the report
        (``"pcss"``, ``"ssao_blur"``, ``"default"``).
    changes : tuple of (str, object)
        Dotted settings keys and values (``(("shadows.technique", "pcss"),)``);
        empty for ``"default"`` (the profile as it is).
    label : str
        Human-readable name for the report.
    """

    name: str
    changes: tuple[tuple[str, Any], ...]
    label: str

    def apply(self, settings: RenderSettings) -> RenderSettings:
        """The settings this technique renders with, given the user's profile."""
        return settings.replace(**dict(self.changes)) if self.changes else settings


@dataclass(frozen=True)
class Effect:
    """A GL AOV scored against a reference AOV (see the module docstring's table).

    Attributes
    ----------
    name : str
    gl_aov : str
        Key of :attr:`rtcompare.gl.GLResult.aovs`.
    ref_aov : str
        Reference AOV in the store (``references/<scene>/<ref_aov>.exr``).
    mask : {"geometry", "geometry_lit", "all"}
    space : {"display", "linear"}
        ``display``: colour, both sides through ``to_display`` (the GL side is
        already display values when ``gl_is_display``); ``linear``: a scalar AOV
        compared as it is.
    channels : int
        3 for colour, 1 for scalar AOVs.
    gl_is_display : bool
        The GL AOV already holds display values (``display``), so only the
        reference side is transformed.
    techniques : tuple of Technique
        In the order the report lists them (simplest first).
    description : str
    """

    name: str
    gl_aov: str
    ref_aov: str
    mask: str
    space: str
    channels: int
    gl_is_display: bool
    techniques: tuple[Technique, ...]
    description: str

    @property
    def data_range(self) -> float:
        """Peak value of the compared images: 1 for display values and for visibility/AO."""
        return 1.0

    @property
    def channel_axis(self) -> int | None:
        return -1 if self.channels > 1 else None

    @property
    def technique_names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.techniques)

    def technique(self, name: str) -> Technique:
        """The technique called ``name``; :class:`EffectError` listing the valid names otherwise."""
        for t in self.techniques:
            if t.name == name:
                return t
        raise EffectError(f"effect {self.name!r} has no technique {name!r} (expected one of {', '.join(self.technique_names)})")

    def settings_for(self, technique: str | Technique, profile: RenderSettings) -> RenderSettings:
        """Settings to render ``technique`` of this effect with, on top of ``profile``."""
        t = technique if isinstance(technique, Technique) else self.technique(technique)
        return t.apply(profile)


_SHADOW_LABELS = {"none": "no shadows", "hard": "hard shadow map", "pcf": "PCF", "pcss": "PCSS", "raytraced": "ray-traced (BVH)"}
_AO_LABELS = {"none": "no AO", "ssao": "SSAO", "ssao_blur": "SSAO + bilateral blur", "gtao": "GTAO + bilateral blur"}
_MODEL_LABELS = {"blinn_phong": "Blinn-Phong", "ggx": "GGX / Cook-Torrance"}


#: PCSS with its screen-space shadows, a row of its own: contact rays in its penumbrae
#: (``pcss.contact_rays``) and the horizon towards the light on grazed receivers
#: (``pcss.horizon_steps``). They cost lighting time and the back-depth pass per frame,
#: which plain PCSS (the default) does not pay.
CONTACT_RAYS = 4
HORIZON_STEPS = 8
#: The row's blocker search: twice the default's taps. The filter's kernel is the
#: cone of the nearest blocker found, which a denser search finds nearer (thin poles
#: fall between 8 taps' texels): contact_shadows 0.9769 -> 0.9817 SSIM, box_on_plane
#: 0.9860 -> 0.9898 (12 taps: 0.9802, 0.9883; 24: 0.9829, 0.9908), for 6-10 ms more
#: lighting per 512² frame (bench 34 -> 41 ms, box_on_plane 47 -> 57 ms), which is
#: why the default PCSS keeps 8.
CONTACT_BLOCKER_TAPS = 16


def _shadow_techniques() -> tuple[Technique, ...]:
    # ray-traced last: the exact visibility up to its rays, the shadow maps' ceiling
    plain = tuple(Technique(t, (("shadows.technique", t),), _SHADOW_LABELS.get(t, t)) for t in SHADOW_TECHNIQUES if t != "raytraced")
    traced = Technique("raytraced", (("shadows.technique", "raytraced"),), _SHADOW_LABELS["raytraced"])
    contact = Technique("pcss_contact", (("shadows.technique", "pcss"), ("pcss.contact_rays", CONTACT_RAYS), ("pcss.horizon_steps", HORIZON_STEPS),
                                         ("pcss.blocker_taps", CONTACT_BLOCKER_TAPS)),
                        "PCSS + screen-space contact shadows")
    return plain + (contact, traced)


def _ao_techniques() -> tuple[Technique, ...]:
    return tuple(Technique(t, (("ao.technique", t),), _AO_LABELS.get(t, t)) for t in AO_TECHNIQUES)


def _shading_techniques() -> tuple[Technique, ...]:
    return tuple(Technique(m, (("shading.model", m),), _MODEL_LABELS.get(m, m)) for m in SHADING_MODELS)


DEFAULT_TECHNIQUE = Technique("default", (), "profile as it is")

#: Every effect, in report order.
EFFECTS: tuple[Effect, ...] = (
    Effect(
        name="shading",
        gl_aov="shading",
        ref_aov="shading",
        mask=MASK_GEOMETRY,
        space=SPACE_DISPLAY,
        channels=3,
        gl_is_display=False,
        techniques=(DEFAULT_TECHNIQUE,) + _shading_techniques(),
        description="Direct lighting without shadows: the shading model (Blinn-Phong, GGX) against the principled BSDF.",
    ),
    Effect(
        name="shadows",
        gl_aov="visibility",
        ref_aov="visibility",
        mask=MASK_GEOMETRY_LIT,
        space=SPACE_LINEAR,
        channels=1,
        gl_is_display=False,
        techniques=_shadow_techniques(),
        description="Light visibility (shadow factor) where light arrives unshadowed.",
    ),
    Effect(
        name="direct",
        gl_aov="direct",
        ref_aov="direct",
        mask=MASK_GEOMETRY,
        space=SPACE_DISPLAY,
        channels=3,
        gl_is_display=False,
        techniques=(DEFAULT_TECHNIQUE,) + _shadow_techniques() + _shading_techniques(),
        description="Direct lighting with shadows, on display values.",
    ),
    Effect(
        name="ao",
        gl_aov="ao",
        ref_aov="ao",
        mask=MASK_GEOMETRY,
        space=SPACE_LINEAR,
        channels=1,
        gl_is_display=False,
        techniques=_ao_techniques(),
        description="Ambient occlusion against hemisphere visibility within the same radius.",
    ),
    Effect(
        name="full",
        gl_aov="display",
        ref_aov="color",
        mask=MASK_ALL,
        space=SPACE_DISPLAY,
        channels=3,
        gl_is_display=True,
        techniques=(DEFAULT_TECHNIQUE,) + _shadow_techniques() + _shading_techniques(),
        description="The final image against the path-traced image, every pixel, on display values.",
    ),
)

EFFECT_NAMES: tuple[str, ...] = tuple(e.name for e in EFFECTS)


def get_effect(name: str) -> Effect:
    """The effect called ``name``; :class:`EffectError` listing the valid names otherwise."""
    for e in EFFECTS:
        if e.name == name:
            return e
    raise EffectError(f"unknown effect {name!r} (expected one of {', '.join(EFFECT_NAMES)})")


def reference_aovs() -> tuple[str, ...]:
    """Reference AOVs the effects read (each once, in table order)."""
    return tuple(dict.fromkeys(e.ref_aov for e in EFFECTS))


def gl_aovs() -> tuple[str, ...]:
    """GL AOVs the effects read, plus ``mask``."""
    return tuple(dict.fromkeys([e.gl_aov for e in EFFECTS] + ["mask"]))
