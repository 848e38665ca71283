"""The golden data's tolerances, in one place: the golden tests and ``fidelity`` read them.

The reference data's README states them (absolute errors, float64). Where they
come from: the release's outputs were re-located by Newton iteration on a
tolerance-1e-12 integration; independent solutions (closed-form speed plus
quadrature, scipy DOP853 at 1e-12) agree with them to about 1e-10 on smooth
steps, 1e-8 with a belt-speed knot inside a step and 1e-7 with the
exoskeleton's kinked torque. A step's tolerance is two orders above that
agreement; a learning run's are looser where the learner amplifies the
per-step error (the memory's slopes, the positions integrated over a run),
and 30 times looser for the exoskeleton run, whose per-step error is 10 to
100 times the smooth one.
"""

#: ``onestep.csv``: tolerance per kind of case (every output column).
ONESTEP = {"tied": 1e-8, "split": 1e-8, "ramp": 1e-8, "off_nominal": 1e-8, "knot": 1e-7,
           "exo": 1e-6, "exo_negative": 1e-6}

#: ``learning/NAME/expected.csv``: tolerance per column (times :func:`learning_scale`).
LEARNING = {
    **{f"p_good_{i}": 1e-7 for i in range(1, 9)},
    **{f"p_try_{i}": 1e-7 for i in range(1, 9)},
    **{c: 1e-7 for c in ["J", "f_energy", "theta_end_1", "theta_end_2", "step_time_1",
                         "step_time_2", "step_energy_1", "step_energy_2", "state_1", "state_2",
                         "state_5", "context_1", "context_2"]},
    **{f"memory_M_{i}": 1e-6 for i in range(1, 17)},
    "memory_e_1": 1e-6, "memory_e_2": 1e-6,
    **{c: 1e-4 for c in ["state_3", "state_4", "t_start", "t_end"]},
}

#: Relative tolerance of the learner's gradient (relative to max(1, |g|)) and absolute one
#: of the memory's cosine (times :func:`learning_scale`): both are fits to nearly collinear
#: windows, where rounding-level differences in the states move them by far more than the
#: states themselves.
GRADIENT_RELATIVE = 1e-2
MEMORY_COSINE = 1e-3

#: The exoskeleton run's step times: each stride replayed from the release's own state
#: matches within 30 x 1e-7; over the whole run the release's solver error at the torque's
#: kinks (about 5e-7 per step, amplified by the learner) makes an accurate solution drift
#: by up to 3.2e-6, so the whole-run bound is this.
EXO_STEP_TIME_DRIFT = 3.5e-6
EXO_DRIFT_COLUMNS = ("step_time_1", "step_time_2")

#: Factor on :data:`LEARNING` for the exoskeleton run (the README's x30).
_SCALE = {"exo_negative": 30.0}


def learning_scale(case: str) -> float:
    """The factor on the learning tolerances for a case (30 for the exoskeleton run)."""
    return _SCALE.get(case, 1.0)


def learning(case: str) -> dict:
    """``{column: tolerance}`` of a learning case (the drift bound for the exoskeleton
    run's step times)."""
    s = learning_scale(case)
    out = {c: t * s for c, t in LEARNING.items()}
    if case in _SCALE:
        out.update(dict.fromkeys(EXO_DRIFT_COLUMNS, EXO_STEP_TIME_DRIFT))
    return out
