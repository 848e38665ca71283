"""Theories of locomotor adaptation, as changes applied on top of any experiment.

A :class:`Theory` is what the learner minimises or how it senses, written as
static :class:`~locad_jax.model.config.Config` changes (``config``: objective,
sensing path, switches) and parameter changes by dotted name
(``settings``), applied over an experiment's own (:func:`apply`). Adding a
theory is one entry in :data:`THEORIES`; ``locad compare PROTOCOL``
(:mod:`locad_jax.workflows.compare`) runs a protocol under each, as the paper's
Figs. 8-9 do for the classic split belt.
"""

from __future__ import annotations

from typing import NamedTuple


class Theory(NamedTuple):
    """A theory: a one-line description, Config changes, parameter changes, the
    extra per-stride records its columns need (``Experiment.records``) and its free
    parameters (what ``locad fit --theories`` fits for it)."""

    description: str
    config: dict = {}
    settings: dict = {}
    records: tuple = ()
    free: tuple = ("learning_rate",)


_TASK_ERROR = {"objective": "task_error", "sensing": "observer"}
_STATE_ERROR = {"objective": "state_error", "sensing": "observer"}
_NO_LEARNING = {"learning_rate": 0.0, "memory_rate": 0.0, "memory_formation_rate": 0.0}


#: The registered theories by name (``locad compare --theories``).
THEORIES = {
    "energy": Theory(
        "energy minimisation alone (the release's pure-energy run: lambda_energy=1, "
        "nominal_energy=0.068)",
        {"objective": "energy_symmetry"}, {"lambda_energy": 1.0, "nominal_energy": 0.068}),
    "energy-plus-symmetry": Theory(
        "energy plus a small step-length-asymmetry cost (the release's default: "
        "lambda_energy=0.75, nominal_energy=0.051)",
        {"objective": "energy_symmetry"}, {"lambda_energy": 0.75, "nominal_energy": 0.051},
        free=("learning_rate", "lambda_energy")),
    "symmetry": Theory(
        "step-length symmetry alone (Fig. 8a: lambda_energy=0, nominal_energy=0)",
        {"objective": "energy_symmetry"}, {"lambda_energy": 0.0, "nominal_energy": 0.0}),
    "task-error-a": Theory(
        "kinematic task error alone, weighting a: mid-stance speed, at the eq. 11 common-speed "
        "estimate (Fig. 8b-c; docs/beyond/rival-theories.md)", _TASK_ERROR,
        {"nominal_energy": 0.0, "task_error.weight_speed": 1.0, "task_error.weight_length": 0.0,
         "task_error.weight_time": 0.0}, ("common_speed",)),
    "task-error-b": Theory(
        "kinematic task error alone, weighting b: step length and step time (Fig. 8b-c)",
        _TASK_ERROR,
        {"nominal_energy": 0.0, "task_error.weight_speed": 0.0, "task_error.weight_length": 1.0,
         "task_error.weight_time": 1.0}, ("common_speed",)),
    "task-error-state": Theory(
        "kinematic task error alone as the Methods define it, E = s_hat_common - s_bar: the "
        "mid-stance state (lab position, belt- and lab-frame velocity, running sum), equal "
        "weights, at the eq. 11 common-speed estimate (Fig. 8b-c)", _STATE_ERROR,
        {"nominal_energy": 0.0}, ("common_speed",)),
    "fall-risk": Theory(
        "energy plus symmetry plus the follow-up model's fall-risk penalty w Phi on the "
        "centre-of-mass height margin (Kang, Mitra & Seethapathi; docs/beyond/safety.md): "
        "lambda_energy=0.75, nominal_energy=0.051, w=10",
        {"objective": "fall_risk"},
        {"lambda_energy": 0.75, "nominal_energy": 0.051, "fall_risk.weight": 10.0},
        ("com_height_min", "fall_risk_penalty"),
        free=("learning_rate", "lambda_energy", "fall_risk.weight")),
    **{f"proprioceptive-realignment-{pc}": Theory(
        f"learner off, {pc}% proprioceptive recalibration by the eqs. 10-11 observer (Fig. 9)",
        {"sensing": "observer"}, {**_NO_LEARNING, "observer.recalibration": pc / 100},
        ("proprio_correction", "common_speed"), free=("observer.correction_rate",))
        for pc in (50, 100)},
}


def get(name: str) -> Theory:
    """A theory by name (ValueError lists the known ones)."""
    if name not in THEORIES:
        raise ValueError(f"unknown theory {name!r}; known: {', '.join(THEORIES)}")
    return THEORIES[name]


def apply(exp, name: str):
    """The experiment ``exp`` under theory ``name``: its config and settings updated by
    the theory's (the theory's win where both set a field), named ``EXP@THEORY``."""
    th = get(name)
    return exp._replace(name=f"{exp.name}@{name}", config={**exp.config, **th.config},
                        settings={**exp.settings, **th.settings},
                        records=tuple(dict.fromkeys(exp.records + th.records)))
