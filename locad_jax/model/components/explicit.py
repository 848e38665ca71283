"""Explicit feedback on step length asymmetry (slot ``command``, component ``explicit``;
paper Fig. 10, Methods "Interaction with explicit control"): a command module
in parallel with the implicit controller.

On each stride while it is on, the module adds to the nominal step lengths
that the implicit controller commands (the feedforward ``theta_end_n`` of
``p_try``, entries 0 and 3) a correction proportional to the previous
stride's step length asymmetry, to reduce the asymmetry::

    a_prev  = (D_even - D_odd) / (D_even + D_odd)    (previous stride, D = 2 |sin theta_end|)
    D_odd_n  += gain * a_prev
    D_even_n -= gain * a_prev

(``D_n = 2 |sin theta_end_n|`` is the nominal step length; the corrected
angle is ``sign(theta_end_n) arcsin(D_n / 2)``, computed as an increment of
``theta_end_n``). The stabilizing controller
then walks the corrected command; the implicit learner records and learns
from ``p_try``, its own output, never the module's (the paper: "the
implicit module is only aware of its own output"). ``learner_sees = 1`` is
the other reading, kept as a named option: the learner records the command
walked (its output plus the correction), so that it credits the cost to
what was walked (docs/beyond/explicit-feedback.md, "The implicit learner's
deficit").

The module is on for strides starting at ``t_on <= t < t_off`` (the
stride's start time). An experiment's protocol sets ``t_on`` and
``t_off`` from its phases labelled ``explicit-feedback``
(:func:`locad_jax.workflows.experiments.protocol_settings`), so the table's
``phase == "explicit-feedback"`` strides are exactly those the module acts
on. Without such phases the defaults (``t_on = 0``, ``t_off = inf``) keep it on
throughout (``--with explicit --set explicit.gain=0.2`` on any experiment; no phase
label then shows it). Not selected (the default, ``Config.commands=()``), the module is
absent from the computation, so runs are bitwise the release's; a non-zero
gain without it selected is an error.

Its state is the previous stride's step length asymmetry (0 before the
first stride).
"""

import math
from typing import Annotated, NamedTuple

import jax.numpy as jnp
import numpy as np

from ...numerics import trig
from ..component import Column, Component, Record
from ..spec import Spec


class ExplicitFeedback(NamedTuple):
    """Parameters of the explicit-feedback module (group ``explicit`` of Params)."""

    gain: Annotated[float, Spec("explicit feedback: nominal step-length correction per unit of "
                                "the previous stride's step length asymmetry (0: absent)",
                                "leg lengths", 0.0, 1.0)] = 0.0
    t_on: Annotated[float, Spec("explicit feedback acts on strides starting at or after this "
                                "time (set from the protocol's 'explicit-feedback' phases)",
                                "sqrt(L/g)", finite=False)] = 0.0
    t_off: Annotated[float, Spec("explicit feedback acts on strides starting before this time "
                                 "(set from the protocol's 'explicit-feedback' phases)",
                                 "sqrt(L/g)", finite=False)] = math.inf
    learner_sees: Annotated[float, Spec("what the implicit learner records as the controller "
                                        "it tried: 0 its own output p_try (the paper), 1 the "
                                        "command walked (p_try plus the correction)", "0/1",
                                        0.0, 1.0)] = 0.0


class ExplicitState(NamedTuple):
    """The module's state: the previous stride's step length asymmetry (belt-1-fast sign)."""

    sla_prev: jnp.ndarray


def init(group: ExplicitFeedback) -> ExplicitState:
    """State before the first stride: no asymmetry seen yet."""
    return ExplicitState(jnp.zeros((), jnp.float64))


def asymmetry(theta_end):
    """Step length asymmetry ``(D_even - D_odd) / (D_even + D_odd)`` of (..., 2) angles."""
    D = 2.0 * jnp.abs(trig.sin(theta_end))
    return (D[..., 1] - D[..., 0]) / (D[..., 1] + D[..., 0])


def is_on(group: ExplicitFeedback, t):
    """Whether the module acts on the stride starting at time ``t``."""
    return (t >= group.t_on) & (t < group.t_off)


def _add_length(theta, dD):
    """``theta`` whose step length ``2 |sin theta|`` is changed by ``dD`` (written as an
    increment of ``theta``, so that ``dD = 0`` returns ``theta`` bitwise)."""
    half = jnp.abs(trig.sin(theta))
    new = jnp.clip(half + 0.5 * dD, 0.0, 1.0)
    return theta + jnp.sign(theta) * (trig.arcsin(new) - trig.arcsin(half))


def command(state: ExplicitState, group: ExplicitFeedback, p_try, t):
    """The command the controller walks: ``p_try`` with the corrected nominal step lengths.

    Returns:
      ``(p_cmd (8,), correction (2,), on ())``: the corrected controller, the
      nominal step-length changes of the odd and even step (leg lengths; 0
      when off) and whether the module is on.
    """
    p_try = jnp.asarray(p_try)
    on = is_on(group, t)
    dD = jnp.where(on, group.gain * state.sla_prev, 0.0)
    correction = jnp.stack([dD, -dD])
    th = jnp.stack([p_try[0], p_try[3]])
    th_cmd = jnp.where(on, _add_length(th, correction), th)
    p_cmd = p_try.at[0].set(th_cmd[0]).at[3].set(th_cmd[1])
    return p_cmd, correction, on


def update(state: ExplicitState, theta_end) -> ExplicitState:
    """State after a stride with end-of-stance angles ``theta_end`` (2,)."""
    return ExplicitState(asymmetry(theta_end))


class CommandOut(NamedTuple):
    """Output of the module's ``command`` hook."""

    p_cmd: jnp.ndarray        # (8,) the corrected command
    correction: jnp.ndarray   # (2,) nominal step-length changes of the odd and even step
    on: jnp.ndarray           # () bool, whether the module acts on this stride
    p_learn: jnp.ndarray      # (8,) what the learner records: p_try, or p_cmd (learner_sees)


def _command(state, inputs, params):
    p_cmd, correction, on = command(state, params.explicit, inputs.p_cmd, inputs.t)
    p_learn = jnp.where(params.explicit.learner_sees > 0.5, p_cmd, inputs.p_learn)
    return state, CommandOut(p_cmd, correction, on, p_learn)


def _update(state, inputs, params):
    return update(state, inputs.outs.theta_end), ()


def _record(state, inputs, params):
    out = inputs.outputs["command"]
    return state, {"explicit_correction": out.correction,
                   "explicit_on": out.on.astype(out.correction.dtype)}


COMPONENT = Component(
    "explicit", "command", params=ExplicitFeedback,
    hooks={"command": _command, "update": _update, "record": _record},
    init=lambda params, start: init(params.explicit),
    records=(
        Record("explicit_correction", (2,), "leg lengths", "the explicit module's changes to "
               "the nominal step lengths of the odd and even step", (
                   Column("explicit_correction", "explicit-feedback experiments only: the "
                          "explicit module's change to the odd step's nominal step length (the "
                          "even step's gets minus it), gain x the previous stride's "
                          "step_length_asymmetry_belt1fast; 0 while it is off"), None), fill=0.0),
        Record("explicit_on", (), "0/1", "whether the explicit module acts on the stride",
               fill=0.0),
    ),
    active=lambda g: bool(np.any(np.asarray(g.gain) != 0.0)),
    doc="explicit step-length-asymmetry feedback in parallel with the implicit controller",
)
