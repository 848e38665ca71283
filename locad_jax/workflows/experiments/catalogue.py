"""The built-in experiments: the release's 45 run types and the paper's experiments beyond them.

Each is an :class:`~locad_jax.workflows.experiments.experiment.Experiment`
(figure numbers: the release's run types carry the release's numbering,
which predates the paper's: the release's "figure3*" are the paper's
Fig. 4a-d, "figure4*" its Fig. 5, "figure5*" its Fig. 3; the release's
run-type name is each one's alias). Numbers the paper leaves unstated are
chosen here and say so in the description (docs/beyond/).
"""

from ...model.constants import time_unit as _time_unit
from .. import protocols as pr
from .. import theories as _th
from .experiment import Experiment

def _e(name, alias, figure, description, protocol, n, spread=0.0, config=None, **settings):
    return Experiment(name, alias, figure, description, protocol, n, settings, spread,
                      config or {})


_C = pr.CLASSIC_SPLIT_BELT
_EXO = dict(zip(("exo.magnitude", "exo.half_width", "exo.start_angle"), (0.2, 0.1, 0.1)))
_EXO_ON = 160.67292700913933   # 50 s after the start (non-dimensional)
_WITH_EXO = {"devices": ("exo",)}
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
       config=_WITH_EXO, **{**_EXO, "exo.magnitude": -0.2, "exo.start_time": _EXO_ON}),
    _e("exo-positive", "suppfigure4ExoStateDependent_positive", "Supp. Fig. 4",
       "tied belts, assistive state-dependent exoskeleton from 50 s", pr.EXO_TIED, 150,
       config=_WITH_EXO, **{**_EXO, "exo.start_time": _EXO_ON}),
    _e("explicit-feedback-0", "", "Fig. 10 (protocol 0)",
       "classic split belt without explicit feedback (the reference for protocols 1, 2)", _C,
       3950),
    Experiment("explicit-feedback-1", "", "Fig. 10c (protocol 1)",
               f"explicit step-length-asymmetry feedback (gain {EXPLICIT_GAIN:g}, chosen) from "
               "2 to 7 min of adaptation (chosen)", pr.EXPLICIT_FEEDBACK_ADAPTATION, 3950,
               {"explicit.gain": EXPLICIT_GAIN}, config={"commands": ("explicit",)},
               records=("explicit_correction",)),
    Experiment("explicit-feedback-2", "", "Fig. 10d (protocol 2)",
               f"explicit step-length-asymmetry feedback (gain {EXPLICIT_GAIN:g}, chosen) from "
               "0.5 to 2.5 min of de-adaptation (chosen)", pr.EXPLICIT_FEEDBACK_DEADAPTATION,
               3950, {"explicit.gain": EXPLICIT_GAIN}, config={"commands": ("explicit",)},
               records=("explicit_correction",)),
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
        config={"devices": ("exo_periodic",)}, varied={"exo_periodic.phase": (0.0, 1.0)},
        records=("impulse_phase",))


_ALL += [_periodic(tag, period, learn) for learn in (True, False)
         for tag, period in (("faster", 3.53), ("slower", 3.83))]


# The Methods' wiring of the same device (docs/beyond/periodic-exo.md, "The phase in the
# learner"): the impulse phase in the learner's state, the nominal lead in the controller it
# tunes (device exo_periodic_learned), the lead starting 0.2 of a period after heel strike,
# over 2000 strides (chosen: long enough for the learner's capped steps to move the lead).
_PERIODIC_LONG = pr.Protocol([pr.Phase(30, -0.35, -0.35, "baseline"),
                              pr.Phase(2600, -0.35, -0.35, "adaptation")], ramp_s=3.0)


def _periodic_learned(tag, period):
    base = _periodic(tag, period)
    return base._replace(
        name=f"periodic-exo-{tag}-learned-lead",
        description=base.description + "; the impulse phase in the learner's state and the "
        "nominal lead in the controller it tunes, starting 0.2 of a period after heel strike, "
        "2000 strides",
        protocol=_PERIODIC_LONG, n_strides=2000,
        settings={**base.settings, "exo_periodic.nominal_lead": round(0.92 + 0.2 * period, 4)},
        config={"devices": ("exo_periodic_learned",)}, records=("impulse_phase", "impulse_lead"))


_ALL += [_periodic_learned(tag, period) for tag, period in (("faster", 3.53), ("slower", 3.83))]


# Rival theories of split-belt adaptation (paper Figs. 8-9, docs/beyond/rival-theories.md):
# the classic protocol under a theory of locad_jax.workflows.theories.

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
    _rival("task-error-state", "Fig. 8b-c", "classic split belt, the Methods' task error alone: "
           "the mid-stance state against the tied state at the eq. 11 common-speed estimate "
           "(chosen: a_common 0.1/step, equal weights, scale 1)", "task-error-state"),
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
_METRO_CONFIG = {"pacing": ("metronome",), "devices": ("exo_freq",)}
_FREQ_CONFIG = {"devices": ("exo_freq",)}
_DELAY_PROTOCOL = pr.Protocol([pr.Phase(60, _FV, _FV, "baseline"),
                               pr.Phase(1500, _FV, _FV, "adaptation")], ramp_s=3.0)
_QUIET = {"energy_noise_mult": 0.0, "energy_noise_add": 0.0, "velocity_noise": 0.0}

_ALL += [
    Experiment("exo-metronome", "", "Fig. 4e",
               "step-frequency-dependent exoskeleton from 60 s with high sensory noise "
               f"(energy_noise_add {EXO_HIGH_NOISE:g}); 600 s metronome sweep 0.53-0.65 "
               "steps/time unit (broad experience), then exo alone again",
               _METRO_PROTOCOL, 1750, {**_METRO, "energy_noise_add": EXO_HIGH_NOISE},
               config=_METRO_CONFIG),
    Experiment("exo-metronome-down-first", "", "Fig. 4e",
               "exo-metronome with the sweep reversed (down first: it ends coming from the "
               "high, lower-cost frequencies)",
               _METRO_PROTOCOL, 1750, {**_METRO, "energy_noise_add": EXO_HIGH_NOISE,
                                       "metronome.depth": -0.1}, config=_METRO_CONFIG),
    Experiment("exo-metronome-low-noise", "", "Fig. 4e",
               "exo-metronome with the release's low sensory noise: spontaneous adaptation",
               _METRO_PROTOCOL, 1750, _METRO, config=_METRO_CONFIG),
    Experiment("exo-delay-none", "", "Supp. Fig. 7",
               "step-frequency-dependent exoskeleton from 60 s, no delay, no sensory noise",
               _DELAY_PROTOCOL, 1450, {**_FEXO, **_QUIET}, config=_FREQ_CONFIG),
    Experiment("exo-delay", "", "Supp. Fig. 7",
               "as exo-delay-none, assistance set by the measured duration of the previous step "
               "(delay 1 step)",
               _DELAY_PROTOCOL, 1450, {**_FEXO, **_QUIET, "exo_freq.delay": 1.0},
               config=_FREQ_CONFIG),
    Experiment("exo-delay-stride", "", "Supp. Fig. 7",
               "as exo-delay-none, assistance set by the measured duration of the step two steps "
               "back (delay 2 steps: one stride)",
               _DELAY_PROTOCOL, 1450, {**_FEXO, **_QUIET, "exo_freq.delay": 2.0},
               config=_FREQ_CONFIG),
]

# The lab's follow-up model (Kang, Mitra & Seethapathi; MIT-Motor-Control/invLocAd,
# matlab/manuscript/README.md: its manuscript engine's settings and protocol, their
# docs/model.md: the fall-risk objective). docs/beyond/safety.md.
#: Strides of a safety-split trial: the engine's budget, 2 time units per step over the
#: 2,760 s protocol (2,760 s / sqrt(1 m / g) / 4: their 2,161 iterations of 2 steps).
SAFETY_STRIDES = 2161
#: Speed differences d (m/s) of the follow-up's three conditions.
SAFETY_SPEED_DIFFERENCES = (0.4, 0.7, 1.0)
#: The engine's settings that differ from the release's (their README's table).
SAFETY_SETTINGS = {"learning_rate": 0.02, "exploration": 0.01, "lambda_energy": 0.5,
                   "trust_region": 0.5, "energy_noise_mult": 0.01, "memory_rate": 0.0,
                   "memory_formation_rate": 0.0, "vfoot_nominal": -0.5}
SAFETY_CONFIG = {"objective": "fall_risk", "fall_com_height": 0.0}


def _safety(d: float) -> Experiment:
    return Experiment(
        f"safety-split-{d:.1f}", "", "follow-up (Kang et al.)",
        f"the follow-up's manuscript protocol: 1 min tied, 45 min split (from a 25 s ramp) at "
        f"(1 +- {d:g}/2) m/s halved (their speed divisor 2, in units of sqrt(g x 1 m): "
        f"belts {0.5 * (1 + d / 2):g}/{0.5 * (1 - d / 2):g}), leg length 1 m (their time "
        "unit sqrt(1 m / g)); their engine's learning rate 0.02, exploration 0.01, energy "
        "weight 0.5, trust region 0.5 sigma sqrt 8, energy noise 1%, memory off, nominal belt "
        "speed -0.5 in the velocity feedback, a fall when the mass passes below the ground; "
        "objective fall_risk (w = fall_risk.weight, default 0)",
        pr.safety_split(d), SAFETY_STRIDES, dict(SAFETY_SETTINGS), config=dict(SAFETY_CONFIG),
        records=("com_height_min", "fall_risk_penalty"))


_ALL += [_safety(d) for d in SAFETY_SPEED_DIFFERENCES]

#: The built-in experiments, in the order ``locad experiments`` lists them.
BUILTIN = tuple(_ALL)
