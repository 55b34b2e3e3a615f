"""Which effects a scene calls for : compute only what changes the picture.

Before the passes, every effect is decided from the scene, the sky and the settings, and the
decision and its reason go into ``--stats`` (``effects``). Each automatic skip is exact:

- ``direct_light`` (layer-3 passes and the sun's terms): skipped when the sun is below the
  horizon or the sky model has no direct sun; E_sun is then exactly 0.
- ``specular``: skipped when no visible material has a specular term (ks = 0 everywhere).
- ``skylight`` (skylight passes and eq. 1): skipped when no box element carries sky energy
  (night, or P = 1 where Nagata's sky vanishes); E_sky is then exactly 0.
- ``seasonal_correction``: skipped when the scene fixes the sun and sky energies itself (the
  standard skies) or turns it off (``atmosphere.seasonal_correction = false``).
- ``sky_occlusion``: the skylight passes themselves; skipped only when the scene has no polygon.
- Layer-3 passes of points whose sun disc is certainly clear or certainly covered (proposed
  method): classified by `culling.CandidateSelector.classify_sun` (layer 3's own narrow view
  volume, tested exactly per polygon; one polygon containing the whole disc window) and given
  a visible fraction of 1 or 0 without a pass; counted in the stats as ``sun_passes_skipped``
  and ``sun_passes_skipped_hidden``; effect ``sun_classification``, off unless forced on, since it
  measured slower than the cheap passes it saves on the default scene. Points facing away from the sun get
  no pass either (no sun terms).

``[render] effects = {specular = true, direct_light = false, ...}`` forces an effect on or off
(``"auto"`` is the default). Forcing on an effect that auto would skip costs time and changes
nothing (the benchmark measures the shortcut that way); forcing one off changes the result
(``sky_occlusion = false`` gives the unoccluded sky, ``direct_light = false`` no sun).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from lumiscape.errors import InputError

EFFECTS = ("skylight", "sky_occlusion", "direct_light", "sun_classification", "specular", "seasonal_correction")


@dataclass
class EffectPlan:
    """Decisions: effect -> (run: bool, reason: str)."""

    decisions: dict = field(default_factory=dict)

    def runs(self, name) -> bool:
        return self.decisions[name][0]

    def as_stats(self) -> dict:
        return {k: {"ran": run, "reason": why} for k, (run, why) in self.decisions.items()}


def parse_forced(cfg) -> dict:
    """The ``[render] effects`` table: effect -> True, False or 'auto' (validated)."""
    forced = cfg.get("effects", {})
    if not isinstance(forced, dict):
        raise InputError(f"render.effects = {forced!r}: expected a table like {{specular = false}}")
    for k, v in forced.items():
        if k == "seasonal_correction":
            raise InputError("render.effects.seasonal_correction: set atmosphere.seasonal_correction instead")
        if k not in EFFECTS:
            raise InputError(f"render.effects.{k}: unknown effect (known: {', '.join(EFFECTS[:-1])})")
        if v not in (True, False, "auto"):
            raise InputError(f"render.effects.{k} = {v!r}: expected true, false or \"auto\"")
    return {k: v for k, v in forced.items() if v != "auto"}


def plan_effects(scene, illumination, forced: dict, specular_visible: bool | None) -> EffectPlan:
    """Decide every effect for one render or point set.

    specular_visible: whether any visible point's material has ks > 0 (None: no camera, the
    irradiance command, where specular light is not computed).
    """
    auto = {}
    sun = illumination.sun
    if not sun.above_horizon:
        auto["direct_light"] = (False, f"sun below the horizon (altitude {sun.altitude_deg:.2f} deg)")
    elif not illumination.sun_up:
        auto["direct_light"] = (False, "the sky model has no direct sun")
    else:
        auto["direct_light"] = (True, "sun above the horizon")
    # Off unless forced: on the default scene the classification costs more than the layer-3
    # passes it saves, which the candidate lists already make cheap (benchmarks/effects.py: 0.92x).
    auto["sun_classification"] = ((False, "costs more than the layer-3 passes it would save (measured)")
                                  if auto["direct_light"][0] else (False, "no direct light"))
    if specular_visible is None:
        auto["specular"] = (False, "no camera: irradiance only")
    elif specular_visible:
        auto["specular"] = (True, "a visible material has a specular term")
    else:
        auto["specular"] = (False, "every visible material is purely diffuse")
    has_sky = bool(illumination.box.sky_mask.any() and illumination.box.C.sum() > 0)
    auto["skylight"] = (True, "the sky carries energy") if has_sky else (False, "no sky energy (night or P = 1)")
    auto["sky_occlusion"] = ((True, "the scene has polygons") if scene.n_polygons else (False, "no polygons"))
    if not auto["skylight"][0]:
        auto["sky_occlusion"] = (False, "no skylight")
    if illumination.correction is not None:
        auto["seasonal_correction"] = (True, f"physical sky, P = {illumination.correction.P:.3f} ({illumination.correction.P_source})")
    elif getattr(illumination.model, "physical", False):
        auto["seasonal_correction"] = (False, "turned off by atmosphere.seasonal_correction")
    else:
        auto["seasonal_correction"] = (False, "the scene fixes the sky and sun energies (standard sky)")
    plan = EffectPlan()
    for name in EFFECTS:
        run, why = auto[name]
        if name in forced:
            if forced[name] != run:
                why = f"forced {'on' if forced[name] else 'off'} (auto: {why})"
            run = forced[name]
        plan.decisions[name] = (run, why)
    return plan
