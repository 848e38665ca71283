"""Swing dynamics of a point-mass foot (slot ``swing``, component ``point_foot``; Fig. 2b).

The paper: "a point-mass foot, propelled forward with an initial impulse and
the foot mass coasting forward passively until heel-strike". The release has
no such dynamics (its foot mass ``m_f = 0.05`` only prices the swing,
docs/MODEL.md, "One step", item 6); this component adds them so that a heavier foot changes the
walker mechanically, and reduces exactly (bitwise) to the release's walker
when both feet have the default mass.

Legs and steps. Leg 1 stands on belt 1 in odd steps, leg 2 on belt 2 in even
steps. In step k the *swing* foot is the other leg's: foot 2 in odd steps,
foot 1 in even steps; it lands at the step's heel strike, so the even step's
length ``D_even`` is the step of foot 1 ("foot 1's step", the analogue of the
fast leg's step when belt 1 is fast). After push-off the stance leg's foot
lifts off and swings during the second half of the step.

Equations (non-dimensional: masses in body mass, lengths in leg lengths).
The swing foot lifts off at the previous push-off, ``D_prev`` behind the new
stance foot (``D_prev``: the previous step's realised length), and lands
``D`` ahead of it, so in the frame of the stance foot's belt it travels
``D_prev + D`` (exact on tied belts; on split belts the two belts' relative
motion is neglected). It is propelled by an impulse ``I`` and coasts
passively at belt-frame speed ``I / m`` until heel strike. The controller's
command ``theta_cmd`` (the release's end-of-stance angle) plans the swing of
the default foot ``m_0 = C.FOOT_MASS``: the impulse that carries ``m_0`` over
``D_prev + D_cmd`` (``D_cmd = 2 sin theta_cmd``) in the planned swing time.
A foot of mass ``m`` given that impulse coasts at ``r = m_0 / m`` times the
planned speed and covers ``r (D_prev + D_cmd)`` in that time, so it lands at

    D = r (D_prev + D_cmd) - D_prev = D_cmd - (1 - r) (D_prev + D_cmd),

and the step ends (push-off and heel strike, rigid unit legs) at the leg
angle where the foot lands, ``sin theta_e = D / 2``. A heavier foot
(``r < 1``) takes a shorter step; a lighter one a longer step. The step is
computed as ``theta_e = theta_cmd + (asin(D / 2) - asin(sin theta_cmd))``,
which is bitwise ``theta_cmd`` when ``m = m_0`` (``1 - r = 0``). The swing
cost (docs/MODEL.md, "One step") uses each foot's own mass: ``C1`` (mid-stance to heel
strike) the swing foot's, ``C3`` (push-off to mid-stance) the stance leg's
foot, which lifts off at push-off.

The protocol's change of mass is ``body.added_mass`` (2,), on for strides
that start in ``[body.added_on, body.added_off)`` (non-dimensional time):
foot masses ``m = body.foot_mass + added_mass * on``. The memory's
``foot_mass`` context (:mod:`locad_jax.model.components.memory`) is the added mass that is on.
"""

import math
from typing import Annotated, NamedTuple

import jax.numpy as jnp
import numpy as np

from ...numerics import trig
from .. import constants as C
from ..component import Column, Component, Record
from ..controller import Controls
from ..hooks import Landing
from ..spec import Spec


class Body(NamedTuple):
    """Per-leg foot masses and the protocol's added mass (defaults: the release)."""

    foot_mass: Annotated[np.ndarray, Spec("mass of foot 1 and foot 2 (the swing's point mass; "
                                          "the release's 0.05 for both)", "body masses",
                                          lo=0.005, hi=0.2, shape=(2,))] = np.full(2, C.FOOT_MASS)
    added_mass: Annotated[np.ndarray, Spec("mass added to foot 1 and foot 2 while "
                                           "added_on <= t < added_off", "body masses",
                                           lo=0.0, hi=0.1, shape=(2,))] = np.zeros(2)
    added_on: Annotated[float, Spec("time from which the added mass is worn (stride start)",
                                    "time unit sqrt(L/g) (0.311 s)", lo=0.0)] = 0.0
    added_off: Annotated[float, Spec("time from which the added mass is removed (stride start)",
                                     "time unit sqrt(L/g) (0.311 s)", lo=0.0,
                                     finite=False)] = math.inf


class SwingState(NamedTuple):
    """State of the swing component."""

    D_prev: jnp.ndarray   # () realised length of the previous step (leg lengths)


def init(p_default) -> SwingState:
    """The previous step of a run's first step: the default even step's length."""
    return SwingState(2.0 * trig.sin(jnp.asarray(p_default, jnp.float64)[3]))


def added(body: Body, t):
    """Added mass (2,) worn by a stride starting at time ``t``."""
    on = (t >= body.added_on) & (t < body.added_off)
    return jnp.where(on, jnp.asarray(body.added_mass, jnp.float64), 0.0)


def foot_masses(body: Body, t):
    """Foot masses (2,) of a stride starting at ``t``: ``foot_mass + added``."""
    return jnp.asarray(body.foot_mass, jnp.float64) + added(body, t)


def land(state: SwingState, controls: Controls, m_swing):
    """Where the swing foot of mass ``m_swing`` lands: the realised controls.

    Returns ``(controls with theta_end realised, new state)``.
    """
    theta_cmd = controls.theta_end
    s_cmd = trig.sin(theta_cmd)
    shortfall = 1.0 - C.FOOT_MASS / m_swing
    s = s_cmd - 0.5 * shortfall * (state.D_prev + 2.0 * s_cmd)
    theta_e = theta_cmd + (trig.arcsin(s) - trig.arcsin(s_cmd))
    return controls._replace(theta_end=theta_e), SwingState(2.0 * s)


def step_masses(m, step_odd: bool):
    """``(swing foot, stance foot)`` masses of a step from the feet's (2,) masses."""
    return (m[1], m[0]) if step_odd else (m[0], m[1])


def _land(state: SwingState, inputs, params):
    m_step = step_masses(foot_masses(params.body, inputs.t), inputs.step_odd)
    controls, state = land(state, inputs.controls, m_step[0])
    return state, Landing(controls, m_step)


def _record(state, inputs, params):
    return state, {"foot_mass": foot_masses(params.body, inputs.t_start)}


#: The swing foot as a point mass (the release's walker with the default masses, bitwise).
COMPONENT = Component(
    "point_foot", "swing", params=Body, group="body",
    hooks={"land": _land, "record": _record},
    init=lambda params, start: init(start.p_default),
    records=(Record("foot_mass", (2,), "body masses", "masses of foot 1 and foot 2 during the stride", (
        Column("foot_mass_1", "foot-mass experiments: mass of foot 1 (swings in even steps, so "
                              "its step is step_length_even) during the stride; the experiments "
                              "load foot 1, so on their tied belts step_length_asymmetry and "
                              "step_time_asymmetry are relative to the loaded leg, (loaded - "
                              "unloaded)/(loaded + unloaded)"),
        Column("foot_mass_2", "foot-mass experiments: mass of foot 2 (swings in odd steps)"))),),
    active=lambda body: bool(np.any(np.asarray(body.added_mass) != 0)
                             or np.any(np.asarray(body.foot_mass) != C.FOOT_MASS)),
    doc="a point-mass foot propelled by an impulse, coasting to heel strike",
)
