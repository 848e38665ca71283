"""Named experiments: the release's 45 run types as data.

An experiment is a protocol, the parameter changes from the defaults, the
number of strides and the paper figure it reproduces (the release's
numbering, which predates the paper's: the release's "figure3*" are the
paper's Fig. 4a-d, "figure4*" its Fig. 5, "figure5*" its Fig. 3). Each
carries the release's run-type name as an alias. Users add their own in a
TOML file (:func:`load_toml`).
"""

from __future__ import annotations

import math
import os
from typing import NamedTuple

try:
    import tomllib
except ModuleNotFoundError:   # Python < 3.11
    import tomli as tomllib

from . import protocols as pr
from .constants import time_unit as _time_unit


class Experiment(NamedTuple):
    """A runnable experiment.

    Attributes:
      name: readable name (used by the command line).
      alias: the release's run-type name ("" for user experiments).
      figure: the paper figure it reproduces.
      description: one line.
      protocol: the belt protocol.
      n_strides: strides simulated.
      settings: parameter changes from the defaults (``Params`` names,
        ``exo.<field>`` for the exoskeleton).
      learning_rate_spread: per-participant learning rate
        ``alpha (1 + spread n)``, ``n ~ N(0, 1)`` (the release's
        inter-participant variability).
      config: static :class:`~locad_jax.config.Config` changes (components
        such as ``objective``; switches), e.g. ``{"objective": "energy"}``.
      varied: parameters drawn per participant from the participant's key:
        ``{name: (lo, hi)}`` uniform on [lo, hi) (e.g. a device's initial
        phase spread over the cycle), or ``{name: Dist}`` a distribution
        around the nominal value (:mod:`locad_jax.variability`:
        ``lognormal:0.25``, ``truncnormal:...``); a distribution of
        ``learning_rate`` replaces ``learning_rate_spread``.
      records: per-stride records beyond the table's own that this
        experiment's columns need (see :data:`locad_jax.table.EXTRA_COLUMNS`).
    """

    name: str
    alias: str
    figure: str
    description: str
    protocol: pr.Protocol
    n_strides: int
    settings: dict
    learning_rate_spread: float = 0.0
    config: dict = {}
    varied: dict = {}
    records: tuple = ()

    def params(self, **overrides) -> Params:
        """Default parameters with the protocol's settings (:func:`protocol_settings`),
        this experiment's settings and ``overrides``, in that order."""
        from .params import Params, replace_params

        settings = {**protocol_settings(self.protocol), **self.settings}
        return replace_params(replace_params(Params(), **settings), **overrides)

    def population(self, keys, **overrides):
        """``(params, schedule)`` of a population with one key per participant.

        Per-participant draws (learning-rate spread, belt noise) use keys
        folded from the participant's key, apart from its simulation noise.
        """
        import jax
        import jax.numpy as jnp

        from . import variability as va

        params = self.params(**overrides)
        dists = {k: v for k, v in self.varied.items() if isinstance(v, va.Dist)}
        if self.learning_rate_spread and "learning_rate" not in dists:
            z = jax.vmap(lambda k: jax.random.normal(jax.random.fold_in(k, 1_000_001)))(keys)
            params = params._replace(
                learning_rate=jnp.asarray(params.learning_rate) * (1.0 + self.learning_rate_spread * z))
        from .params import replace_params

        legacy = sorted((k, v) for k, v in self.varied.items() if k not in dists)
        for j, (name, (lo, hi)) in enumerate(legacy):
            u = jax.vmap(lambda k: jax.random.uniform(jax.random.fold_in(k, 1_000_003 + j)))(keys)
            params = replace_params(params, **{name: lo + (hi - lo) * u})
        if dists:
            from .params import flat_params

            nominal = flat_params(params)
            for name, dist in sorted(dists.items()):
                va.validate(name, dist, nominal[name])
                params = replace_params(params, **{name: va.draw(keys, name, dist, nominal[name])})
        belt_keys = jax.vmap(lambda k: jax.random.fold_in(k, 1_000_002))(keys)
        schedule = pr.schedules(self.protocol, belt_keys)
        return params, schedule

    @property
    def varied_names(self) -> tuple:
        """Parameters drawn per participant (recorded as table columns): ``varied``'s
        and ``learning_rate`` under a learning-rate spread."""
        names = set(self.varied) | ({"learning_rate"} if self.learning_rate_spread else set())
        return tuple(sorted(names))

    def with_vary(self, dists: dict) -> Experiment:
        """This experiment with parameter distributions ``{name: Dist or text}`` added
        (:mod:`locad_jax.variability`); one of ``learning_rate`` replaces the
        learning-rate spread, and ``none`` removes a parameter's variation."""
        from . import variability as va

        varied = dict(self.varied)
        spread = self.learning_rate_spread
        for name, d in dists.items():
            va.check_name(name)
            d = va.parse(name, d)
            varied.pop(name, None)
            if name == "learning_rate":
                spread = 0.0
            if not d.none:
                varied[name] = d
        return self._replace(varied=varied, learning_rate_spread=spread)

    def to_dict(self) -> dict:
        """Everything that defines the experiment, JSON-ready (see :meth:`from_dict`)."""
        p = self.protocol
        return {"name": self.name, "alias": self.alias, "figure": self.figure,
                "description": self.description, "n_strides": self.n_strides,
                "settings": {k: _plain(v) for k, v in self.settings.items()},
                "learning_rate_spread": self.learning_rate_spread, "config": _plain(self.config),
                "varied": {k: v.text if hasattr(v, "kind") else list(v)
                           for k, v in self.varied.items()},
                "records": list(self.records),
                "protocol": {"phases": [ph._asdict() for ph in p.phases], "ramp_s": p.ramp_s,
                             "leg_length": p.leg_length, "speeds_in": p.speeds_in,
                             "noise": None if p.noise is None else p.noise._asdict()}}

    @classmethod
    def from_dict(cls, d: dict) -> Experiment:
        """The experiment of :meth:`to_dict` (numbers may be "inf"/"nan" strings)."""
        import numpy as np

        p = d["protocol"]
        protocol = pr.Protocol([pr.Phase(**ph) for ph in p["phases"]], float(p["ramp_s"]),
                               float(p["leg_length"]), p["speeds_in"],
                               None if p["noise"] is None else pr.BeltNoise(**p["noise"]))
        settings = {k: np.asarray(v, float).tolist() if isinstance(v, list) else float(v)
                    for k, v in d["settings"].items()}
        config = {k: tuple(v) if isinstance(v, list) else v for k, v in d.get("config", {}).items()}
        from . import variability as va

        varied = {k: va.parse(k, v) if isinstance(v, str) else (float(v[0]), float(v[1]))
                  for k, v in d.get("varied", {}).items()}
        return cls(d["name"], d["alias"], d["figure"], d["description"], protocol,
                   int(d["n_strides"]), settings, float(d["learning_rate_spread"]), config,
                   varied, tuple(d.get("records", ())))

    @property
    def tied(self) -> bool:
        """Whether the belts are tied throughout (stride frequency is the measure)."""
        k = self.protocol.knots()
        return bool((k[:, 1] == k[:, 2]).all())


def protocol_settings(protocol: pr.Protocol) -> dict:
    """Parameters a protocol sets by its phase labels: the explicit-feedback module's
    window (``explicit.t_on``, ``explicit.t_off``) is the span of the phases labelled
    ``explicit-feedback`` (:data:`locad_jax.explicit.LABEL`), so that the module acts
    on exactly the strides the table labels so."""
    from .explicit import LABEL

    span = protocol.span(LABEL)
    return {} if span is None else {"explicit.t_on": span[0], "explicit.t_off": span[1]}


def _plain(v):
    """JSON-ready copy of a setting or config value (tuples and arrays as lists)."""
    import numpy as np

    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (tuple, list, np.ndarray)):
        return [_plain(x) for x in v]
    return v.item() if isinstance(v, np.generic) else v


def _e(name, alias, figure, description, protocol, n, spread=0.0, **settings):
    return Experiment(name, alias, figure, description, protocol, n, settings, spread)


_C = pr.CLASSIC_SPLIT_BELT
_EXO = dict(zip(("exo.magnitude", "exo.half_width", "exo.start_angle"), (0.2, 0.1, 0.1)))
_EXO_ON = 160.67292700913933   # 50 s after the start (non-dimensional)
#: Explicit-feedback gain (Fig. 10; unstated in the paper, chosen: leg lengths of
#: nominal step-length correction per unit of step length asymmetry).
EXPLICIT_GAIN = 0.2

_ALL = [
    _e("classic-split-belt", "figure2aRegularSplitBelt", "Fig. 2a",
       "classic split belt, energy plus a small asymmetry cost", _C, 3950),
    _e("classic-split-belt-pure-energy", "figure2aRegularSplitBeltPureEnergy", "Fig. 2a",
       "classic split belt, energy only", _C, 3950, lambda_energy=1.0, nominal_energy=0.068),
    _e("classic-split-belt-pure-symmetry", "figure2aAndfig8PureSymmetry", "Fig. 2a / 8a",
       "classic split belt, step-length symmetry only", _C, 3950, lambda_energy=0.0,
       nominal_energy=0.0),
    _e("tied-speed-changes", "figure2cPagliaraTiedBelt", "Fig. 2c",
       "tied belts, speed changed every 2 min (Pagliara)", pr.PAGLIARA_TIED, 1000),
    _e("tied-speed-changes-no-learning", "figure2cPagliaraTiedBelt_NoLearning", "Fig. 2c",
       "tied speed changes with learning and memory off", pr.PAGLIARA_TIED, 1000,
       learning_rate=0.0, memory_rate=0.0, memory_formation_rate=0.0),
    _e("no-learning-no-memory", "figure3aTurnOffMemoryAndLearning", "Fig. 3a (paper 4a)",
       "classic split belt, learner and memory use off", _C, 3950, learning_rate=0.0,
       memory_rate=0.0),
] + [
    _e(f"learning-rate-{tag}", f"figure3bDifferentLearningRates_{alias}", "Fig. 3b (paper 4b)",
       f"classic split belt, learning rate {lr:g}", _C, 3950,
       **({} if lr == 1.2e-4 else {"learning_rate": lr}))
    for tag, alias, lr in [("default", "Default12", 1.2e-4), ("higher", "Higher24", 2.4e-4),
                           ("lower", "Lower04", 4e-5), ("much-lower", "MuchLower001", 1e-5)]
] + [
    _e(f"memory-rate-{tag}", f"figure3cDifferentLearningRatesTowardMemory_{alias}",
       "Fig. 3c (paper 4c)", f"classic split belt, rate toward memory {r:g}", _C, 3950,
       **({} if r == 0.01 else {"memory_rate": r}))
    for tag, alias, r in [("default", "Default01", 0.01), ("higher", "Higher05", 0.05),
                          ("much-higher", "Higher1", 0.1), ("lower", "Lower002", 0.002),
                          ("zero", "Zero", 0.0)]
] + [
    _e(f"sensory-noise-{tag}", f"figure3dDifferentSensoryNoiseLevels{alias}", "Fig. 3d (paper 4d)",
       f"classic split belt, energy sensory noise {lvl:g}", _C, 3950,
       **({} if lvl == 1e-4 else {"energy_noise_mult": lvl, "energy_noise_add": lvl}))
    for tag, alias, lvl in [("default", "Default0p0001", 1e-4), ("0.001", "Higher0p001", 1e-3),
                            ("0.01", "Higher0p01", 1e-2), ("0.05", "Higher0p05", 5e-2),
                            ("0.1", "Higher0p1", 0.1), ("0.2", "Higher0p2", 0.2)]
] + [
    _e("savings", "figure4BasicSavingsProtocolTATADefaultMemoryV3", "Fig. 4 (paper 5)",
       "savings: split, tied washout, split again", pr.SAVINGS_TATA, 5950),
    _e("savings-no-memory", "figure4BasicSavingsProtocolTATANoMemoryV3", "Fig. 4 (paper 5)",
       "savings protocol without movement toward memory", pr.SAVINGS_TATA, 5950, memory_rate=0.0),
    _e("low-feedback-gains", "figure5SeriesOfFeedbackGainsAndFalling", "Fig. 5 (paper 3)",
       "all feedback gains x0.075 with velocity and energy noise: falls", _C, 3950,
       energy_noise_add=0.0025, velocity_noise=0.0025, gain_scaling=0.075),
    _e("interference-tatata", "figure6aInterferenceMaloneBastianTATATA", "Fig. 6a",
       "A, washout, A, washout, A (Malone & Bastian)", pr.MALONE_BASTIAN_TATATA, 4550, 0.25),
    _e("interference-tatbta", "figure6aInterferenceMaloneBastianTATBTA", "Fig. 6a",
       "A, washout, B (belts swapped), washout, A", pr.MALONE_BASTIAN_TATBTA, 4550, 0.25),
    _e("counter-perturbation-ta", "figure6bInterferenceNewExperimentsTA", "Fig. 6b",
       "A alone, no washout (new experiment)", pr.NEW_INTERFERENCE_TA, 950, 0.25),
    _e("counter-perturbation-tba", "figure6bInterferenceNewExperimentsTBA", "Fig. 6b",
       "B then A without washout (new experiment)", pr.NEW_INTERFERENCE_TBA, 1550, 0.25),
    _e("abrupt-no-noise", "figure7aAbruptNoNoise", "Fig. 7a",
       "abrupt split without belt noise", pr.SPLIT_ABRUPT_NO_NOISE, 1350),
    _e("abrupt-noisy", "figure7aAbruptNoisy", "Fig. 7a",
       "abrupt split with belt-speed noise on the fast belt", pr.SPLIT_ABRUPT_NOISY, 1350),
    _e("gelsy-abrupt", "figure7bGradualAbrupt", "Fig. 7b",
       "abrupt split (Torres-Oviedo & Bastian)", pr.GELSY_ABRUPT, 1000),
    _e("gelsy-gradual", "figure7bGradualNoNoise", "Fig. 7b",
       "gradual split without noise (Torres-Oviedo & Bastian)", pr.GELSY_GRADUAL, 1050),
    _e("gelsy-gradual-noisy", "figure7bGradualNoisy", "Fig. 7b",
       "gradual split with belt noise (Torres-Oviedo & Bastian)", pr.GELSY_GRADUAL_NOISY, 1050),
    _e("generalization-awb", "suppfig6aGeneralizationAWB", "Supp. Fig. 6a",
       "large split A, washout, small split B", pr.GENERALIZATION_AWB, 3750),
    _e("generalization-b", "suppfig6aGeneralizationB", "Supp. Fig. 6a",
       "small split B alone", pr.GENERALIZATION_B, 1750),
    _e("generalization-bwb", "suppfig6aGeneralizationBWB", "Supp. Fig. 6a",
       "small split B, washout, B again", pr.GENERALIZATION_BWB, 3750),
    _e("leech-large", "suppfig6bLeech2018PerturbationSizeLarge", "Supp. Fig. 6b",
       "larger split (Leech 2018)", pr.LEECH_LARGE, 3850),
    _e("leech-small", "suppfig6bLeech2018PerturbationSizeSmall", "Supp. Fig. 6b",
       "smaller split (Leech 2018)", pr.LEECH_SMALL, 3850),
    _e("exo-negative", "suppfigure4ExoStateDependent_negative", "Supp. Fig. 4",
       "tied belts, resistive state-dependent exoskeleton from 50 s", pr.EXO_TIED, 150,
       **{**_EXO, "exo.magnitude": -0.2, "exo.start_time": _EXO_ON}),
    _e("exo-positive", "suppfigure4ExoStateDependent_positive", "Supp. Fig. 4",
       "tied belts, assistive state-dependent exoskeleton from 50 s", pr.EXO_TIED, 150,
       **{**_EXO, "exo.start_time": _EXO_ON}),
    _e("explicit-feedback-0", "", "Fig. 10 (protocol 0)",
       "classic split belt without explicit feedback (the reference for protocols 1, 2)", _C,
       3950),
    Experiment("explicit-feedback-1", "", "Fig. 10c (protocol 1)",
               f"explicit step-length-asymmetry feedback (gain {EXPLICIT_GAIN:g}, chosen) from "
               "2 to 7 min of adaptation (chosen)", pr.EXPLICIT_FEEDBACK_ADAPTATION, 3950,
               {"explicit.gain": EXPLICIT_GAIN}, records=("explicit_correction",)),
    Experiment("explicit-feedback-2", "", "Fig. 10d (protocol 2)",
               f"explicit step-length-asymmetry feedback (gain {EXPLICIT_GAIN:g}, chosen) from "
               "0.5 to 2.5 min of de-adaptation (chosen)", pr.EXPLICIT_FEEDBACK_DEADAPTATION,
               3950, {"explicit.gain": EXPLICIT_GAIN}, records=("explicit_correction",)),
    _e("roemmich-abrupt", "suppfigure5RoemmichAbrupt", "Supp. Fig. 5",
       "abrupt split, washout, re-adaptation (Roemmich 2015)", pr.ROEMMICH_ABRUPT, 1550),
    _e("roemmich-extended-gradual", "suppfigure5RoemmichExtendedGradual", "Supp. Fig. 5",
       "gradual split held 10 min, washout, re-adaptation", pr.ROEMMICH_EXTENDED_GRADUAL, 2100),
    _e("roemmich-gradual", "suppfigure5RoemmichGradual", "Supp. Fig. 5",
       "gradual split, washout, re-adaptation", pr.ROEMMICH_GRADUAL, 1550),
    _e("roemmich-gradual-washout", "suppfigure5RoemmichGradualWashout", "Supp. Fig. 5",
       "abrupt split, gradual washout, re-adaptation", pr.ROEMMICH_GRADUAL_WASHOUT, 1550),
    _e("roemmich-short-abrupt", "suppfigure5RoemmichShortAbrupt", "Supp. Fig. 5",
       "short abrupt split, washout, re-adaptation", pr.ROEMMICH_SHORT_ABRUPT, 1100),
]

#: Mass added to foot 1 in the foot-mass experiments (body masses; 10% of the release's foot
#: mass 0.05; the paper does not state it).
FOOT_MASS_ADDED = 0.005


def foot_mass_settings(protocol: pr.Protocol, added: float = FOOT_MASS_ADDED) -> dict:
    """Settings that put ``added`` on foot 1 during the protocol's "adaptation" phase."""
    (_, t_on, t_off), = [b for b in protocol.phase_bounds() if b[0] == "adaptation"]
    return {"body.added_mass": [added, 0.0], "body.added_on": t_on, "body.added_off": t_off}


_FM = pr.FOOT_MASS_TIED
_FM_NOTE = (f"; {FOOT_MASS_ADDED:g} body masses on foot 1 (paper: unstated), memory context the "
            "added mass")
_ALL += [
    Experiment("foot-mass", "", "Fig. 2b",
               "tied belts, mass added to one foot then removed, energy only" + _FM_NOTE,
               _FM, 2000, {**foot_mass_settings(_FM), "lambda_energy": 1.0, "nominal_energy": 0.068},
               config={"objective": "energy", "context": "foot_mass"}, records=("foot_mass",)),
    Experiment("foot-mass-symmetry", "", "Fig. 2b",
               "tied belts, mass added to one foot then removed, energy plus a small asymmetry "
               "cost" + _FM_NOTE, _FM, 2000, foot_mass_settings(_FM),
               config={"context": "foot_mass"}, records=("foot_mass",)),
]


# Periodic exoskeleton (Fig. 2d; devices/periodic.py). Chosen numbers (the paper states none):
# tied belts at the default controller's nominal speed 0.35 (natural stride period 3.68 time
# units, 1.146 s), 30 s without impulses, then one impulse per period of magnitude 0.01 (a jump
# of ~3% of the mid-stance speed, inside the range where entrainment holds: 0.04 is outside it
# for faster impulses), period 4% shorter (3.53) or longer (3.83) than the natural stride,
# initial phases uniform over the cycle, phase gain (0.5 rad, 0) per period of phase deviation.
_PERIODIC_ON = 30.0 / _time_unit()   # 30 s (non-dimensional)
_PERIODIC = pr.Protocol([pr.Phase(30, -0.35, -0.35, "baseline"),
                         pr.Phase(600, -0.35, -0.35, "adaptation")], ramp_s=3.0)
_NO_LEARNING = {"learning_rate": 0.0, "memory_rate": 0.0, "memory_formation_rate": 0.0}


def _periodic(tag, period, learn=True):
    name = f"periodic-exo-{tag}" + ("" if learn else "-no-learning")
    how = "impulse period" + (" 4% shorter" if tag == "faster" else " 4% longer")
    extra = "" if learn else ", learning and memory off (controller only)"
    return Experiment(
        name, "", "Fig. 2d",
        f"tied 0.35, periodic propulsive impulses from 30 s (magnitude 0.01, {how} than the "
        f"natural stride, phase gain 0.5 rad), initial phases spread over the cycle{extra}",
        _PERIODIC, 400,
        {"exo_periodic.magnitude": 0.01, "exo_periodic.period": period,
         "exo_periodic.start_time": _PERIODIC_ON, "exo_periodic.phase_gain": [0.5, 0.0],
         **({} if learn else _NO_LEARNING)},
        varied={"exo_periodic.phase": (0.0, 1.0)}, records=("impulse_phase",))


_ALL += [_periodic(tag, period, learn) for learn in (True, False)
         for tag, period in (("faster", 3.53), ("slower", 3.83))]


# Rival theories of split-belt adaptation (paper Figs. 8-9, docs/beyond/rival-theories.md):
# the classic protocol under a theory of locad_jax.theories (config and settings changes).
from . import theories as _th  # noqa: E402


def _rival(name, figure, description, theory):
    th = _th.get(theory)
    return Experiment(name, "", figure, description, _C, 3950, dict(th.settings),
                      config=dict(th.config), records=th.records)


_ALL += [
    _rival("symmetry-only", "Fig. 8a", "classic split belt, step-length symmetry alone (the "
           "release's pure-symmetry settings)", "symmetry"),
] + [
    _rival(f"task-error-{w}", "Fig. 8b-c", f"classic split belt, kinematic task error alone "
           f"({what}) at the eq. 11 common-speed estimate (chosen: a_common 0.1/step, relative "
           "errors x10)", f"task-error-{w}")
    for w, what in [("a", "weighting a: mid-stance speed"),
                    ("b", "weighting b: step length and step time")]
] + [
    _rival(f"proprioceptive-realignment-{pc}", "Fig. 9", f"classic split belt, learner off, "
           f"{pc}% proprioceptive recalibration (eqs. 10-11; chosen: a_common 0.1/step, a_dv "
           "0.005/stride)", f"proprioceptive-realignment-{pc}")
    for pc in (50, 100)
]


# --- Step-frequency-dependent exoskeleton: broad experience (Fig. 4e) and delay (Supp. Fig. 7)
# Numbers the paper leaves unstated (docs/beyond/exo.md): tied belts at 0.40 (off the memory's
# anchor 0.35, so the belt-speed context can hold a controller), assistance 0.1 M g L peaked at
# step frequency 0.65 (natural 0.589 at this speed) with width 0.05, from 60 s on.
_TU = _time_unit()   # seconds per time unit at the protocols' leg length 0.95 m
_FV = -0.40
_FEXO = {"exo_freq.magnitude": 0.1, "exo_freq.target_frequency": 0.65, "exo_freq.width": 0.05,
         "exo_freq.speed": 0.40, "exo_freq.start_time": 60.0 / _TU}
_METRO_PROTOCOL = pr.Protocol([
    pr.Phase(60, _FV, _FV, "baseline"), pr.Phase(600, _FV, _FV, "adaptation"),
    pr.Phase(600, _FV, _FV, "broad-experience"), pr.Phase(600, _FV, _FV, "re-exposure")],
    ramp_s=3.0)
_METRO = {**_FEXO, "metronome.gain": 0.05, "metronome.start_time": 660.0 / _TU,
          "metronome.end_time": 1260.0 / _TU, "metronome.center_frequency": 0.589,
          "metronome.depth": 0.1, "metronome.cycles": 2.0}
#: Sensory noise of Fig. 4e's non-learners (additive noise on the sensed cost, cost units).
EXO_HIGH_NOISE = 0.01
_DELAY_PROTOCOL = pr.Protocol([pr.Phase(60, _FV, _FV, "baseline"),
                               pr.Phase(1500, _FV, _FV, "adaptation")], ramp_s=3.0)
_QUIET = {"energy_noise_mult": 0.0, "energy_noise_add": 0.0, "velocity_noise": 0.0}

_ALL += [
    Experiment("exo-metronome", "", "Fig. 4e",
               "step-frequency-dependent exoskeleton from 60 s with high sensory noise "
               f"(energy_noise_add {EXO_HIGH_NOISE:g}); 600 s metronome sweep 0.53-0.65 "
               "steps/time unit (broad experience), then exo alone again",
               _METRO_PROTOCOL, 1750, {**_METRO, "energy_noise_add": EXO_HIGH_NOISE},
               config={"pacing": "metronome"}),
    Experiment("exo-metronome-down-first", "", "Fig. 4e",
               "exo-metronome with the sweep reversed (down first: it ends coming from the "
               "high, lower-cost frequencies)",
               _METRO_PROTOCOL, 1750, {**_METRO, "energy_noise_add": EXO_HIGH_NOISE,
                                       "metronome.depth": -0.1}, config={"pacing": "metronome"}),
    Experiment("exo-metronome-low-noise", "", "Fig. 4e",
               "exo-metronome with the release's low sensory noise: spontaneous adaptation",
               _METRO_PROTOCOL, 1750, _METRO, config={"pacing": "metronome"}),
    Experiment("exo-delay-none", "", "Supp. Fig. 7",
               "step-frequency-dependent exoskeleton from 60 s, no delay, no sensory noise",
               _DELAY_PROTOCOL, 1450, {**_FEXO, **_QUIET}),
    Experiment("exo-delay", "", "Supp. Fig. 7",
               "as exo-delay-none, assistance set by the previous step's frequency (delay 1 step)",
               _DELAY_PROTOCOL, 1450, {**_FEXO, **_QUIET, "exo_freq.delay": 1.0}),
    Experiment("exo-delay-stride", "", "Supp. Fig. 7",
               "as exo-delay-none, assistance set by the frequency two steps back (delay 2 steps)",
               _DELAY_PROTOCOL, 1450, {**_FEXO, **_QUIET, "exo_freq.delay": 2.0}),
]

REGISTRY = {e.name: e for e in _ALL}
ALIASES = {e.alias: e.name for e in _ALL if e.alias}   # the release's run types


def get(name: str) -> Experiment:
    """Experiment by name or release alias (ValueError lists the known ones)."""
    key = ALIASES.get(name, name)
    if key not in REGISTRY:
        raise ValueError(f"unknown experiment {name!r}; known: {', '.join(REGISTRY)} "
                         "(or a release run-type name, see `locad experiments`)")
    return REGISTRY[key]


def find(name: str, base: str = ".") -> Experiment:
    """A built-in experiment by name or alias, or a TOML experiment file (``*.toml``,
    relative to ``base``)."""
    return load_toml(os.path.join(base, name)) if name.endswith(".toml") else get(name)


def read_toml(path) -> dict:
    """A TOML file as a dict; ValueError naming the file if it is missing or not TOML."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{path}: TOML syntax error: {err}") from None
    except OSError as err:
        raise ValueError(f"{path}: cannot read: {err.strerror or err}") from None


def number(path, field: str, value, integer: bool = False, minimum: float | None = None):
    """``value`` checked to be a number (an integer, >= ``minimum``); ValueError names
    the file and the field."""
    kind = "an integer" if integer else "a number"
    if (isinstance(value, bool) or not isinstance(value, (int, float))
            or (integer and (not math.isfinite(value) or value != int(value)))):
        raise ValueError(f"{path}: {field} = {value!r} is not {kind}")
    if minimum is not None and not value >= minimum:
        raise ValueError(f"{path}: {field} = {value!r} must be >= {minimum}")
    return int(value) if integer else float(value)


def load_toml(path) -> Experiment:
    """A user experiment from TOML, in the vocabulary of the built-in ones::

        name = "my-split"
        description = "one-minute split"
        strides = 600
        ramp_s = 10
        speeds_in = "m/s"            # or "nondim" (default)
        learning_rate_spread = 0.0
        [vary]                       # per-participant distributions (locad_jax.variability)
        learning_rate = "lognormal:0.25"
        [config]                     # static switches (locad_jax.Config fields)
        objective = "energy"
        [settings]                   # Params names (`locad params`)
        learning_rate = 2e-4
        exo = { magnitude = 0.2 }    # or "exo.magnitude" = 0.2
        [[phase]]
        seconds = 120                # or minutes = 2
        v1 = -1.1
        v2 = -1.1                    # default: v1
        label = "baseline"
        [[phase]]
        seconds = 60
        v1 = -1.5
        v2 = -0.75
        label = "adaptation"

    Raises:
      ValueError: one line naming the file and the field.
    """
    from .params import validate_params

    d = read_toml(path)
    known = {"name", "description", "figure", "strides", "ramp_s", "speeds_in", "leg_length",
             "learning_rate_spread", "settings", "phase", "config", "vary"}
    unknown = set(d) - known
    if unknown:
        raise ValueError(f"{path}: unknown key {sorted(unknown)[0]!r}; known: {sorted(known)}")
    for req in ("name", "strides", "phase"):
        if req not in d:
            raise ValueError(f"{path}: missing {req!r}")
    if not isinstance(d["phase"], list) or not d["phase"]:
        raise ValueError(f"{path}: phase: give one or more [[phase]] tables")
    phases = []
    for j, ph in enumerate(d["phase"]):
        where = f"phase {j + 1}"
        bad = set(ph) - {"seconds", "minutes", "v1", "v2", "label", "ramp_s"}
        if bad:
            raise ValueError(f"{path}: {where}: unknown key {sorted(bad)[0]!r}")
        for req in ("v1", "seconds" if "minutes" not in ph else "minutes"):
            if req not in ph:
                raise ValueError(f"{path}: {where}: missing {req!r}")
        secs = (number(path, f"{where} seconds", ph["seconds"], minimum=0) if "seconds" in ph
                else 60.0 * number(path, f"{where} minutes", ph["minutes"], minimum=0))
        v1 = number(path, f"{where} v1", ph["v1"])
        v2 = number(path, f"{where} v2", ph.get("v2", v1))
        ramp = None if "ramp_s" not in ph else number(path, f"{where} ramp_s", ph["ramp_s"],
                                                      minimum=0)
        phases.append(pr.Phase(secs, v1, v2, str(ph.get("label", "")), ramp))
    if d.get("speeds_in", "nondim") not in ("nondim", "m/s"):
        raise ValueError(f"{path}: speeds_in = {d['speeds_in']!r}: 'nondim' or 'm/s'")
    protocol = pr.Protocol(phases, ramp_s=number(path, "ramp_s", d.get("ramp_s", 10.0), minimum=0),
                           leg_length=number(path, "leg_length", d.get("leg_length", 0.95),
                                             minimum=1e-9),
                           speeds_in=d["speeds_in"] if "speeds_in" in d else "nondim")
    settings = {}
    for k, v in d.get("settings", {}).items():
        for name, value in (v.items() if isinstance(v, dict) else [(None, v)]):
            key = k if name is None else f"{k}.{name}"
            settings[key] = number(path, f"[settings] {key}", value)
    config = dict(d.get("config", {}))
    if not isinstance(d.get("config", {}), dict):
        raise ValueError(f"{path}: config: give a [config] table of Config fields")
    from .config import Config

    try:
        Config(**config)
    except TypeError as err:
        raise ValueError(f"{path}: [config] {err}") from None
    except ValueError as err:
        raise ValueError(f"{path}: [config] {err}") from None
    exp = Experiment(str(d["name"]), "", str(d.get("figure", "user")),
                     str(d.get("description", "")), protocol,
                     number(path, "strides", d["strides"], integer=True, minimum=1), settings,
                     number(path, "learning_rate_spread", d.get("learning_rate_spread", 0.0),
                            minimum=0), config)
    if not isinstance(d.get("vary", {}), dict):
        raise ValueError(f"{path}: vary: give a [vary] table of NAME = \"DIST\"")
    try:
        protocol.knots()
        validate_params(exp.params())
    except ValueError as err:
        raise ValueError(f"{path}: [settings] {err}" if "parameter" in str(err)
                         else f"{path}: {err}") from None
    try:
        exp = exp.with_vary(d.get("vary", {}))
        _validate_vary(exp)
    except ValueError as err:
        raise ValueError(f"{path}: [vary] {err}") from None
    return exp


def _validate_vary(exp: Experiment, **overrides) -> None:
    """Check the experiment's distributions against the ranges at its nominal values."""
    from . import variability as va
    from .params import flat_params

    nominal = flat_params(exp.params(**overrides))
    for name, d in exp.varied.items():
        if isinstance(d, va.Dist):
            va.validate(name, d, nominal[name])


def markdown_table() -> str:
    """The experiments page (docs/EXPERIMENTS.md), generated from the registry."""
    lines = [
        "# Experiments", "",
        "Generated by `python -c \"from locad_jax.experiments import markdown_table; "
        "print(markdown_table())\" > docs/EXPERIMENTS.md` (a test checks it is current).",
        "Run one with `locad run NAME` (or the release's run-type name). Figure numbers follow",
        "the release's names; the paper's final numbering is given where it differs.", "",
        "| name | release run type | figure | strides | description | settings |",
        "|---|---|---|---|---|---|",
    ]
    for e in REGISTRY.values():
        sets = dict(e.settings)
        if e.learning_rate_spread:
            sets["learning_rate_spread"] = e.learning_rate_spread
        sets.update({f"config {k}": v for k, v in e.config.items()})
        sets.update({f"{k} per participant": f"uniform [{v[0]:g}, {v[1]:g})"
                     if isinstance(v, tuple) else v.text for k, v in e.varied.items()})
        if e.protocol.noise is not None:
            sets["belt noise"] = f"{e.protocol.noise.sd_mps} m/s every {e.protocol.noise.dt_s} s"
        s = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}: {v}" for k, v in sets.items())
        s = s.replace("|", "\\|")
        lines.append(f"| `{e.name}` | `{e.alias}` | {e.figure} | {e.n_strides} | "
                     f"{e.description} | {s or '-'} |")
    return "\n".join(lines) + "\n"
