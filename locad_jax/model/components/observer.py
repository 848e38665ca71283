"""The belt-speed observer of the paper's eqs. 10-11: a sensing path with its own state.

Proprioception senses the body's speed relative to the stance belt
(``omega``, the controller's usual input) and vision the body's speed
relative to the lab (``v_lab = omega + v_belt``); their difference is a
sensed belt speed. The paper writes speeds as positive magnitudes, and so
does this observer: the sensed belt speed of a step on belt k is
``b = omega - v_lab = -v_belt,k`` (the model's belts move backward, at
negative speeds).

Two timescales (Methods, "Comparison with proprioceptive realignment"):

* fast (eq. 11), every step j, on the stance belt k of that step:
  ``v_common <- v_common + a_common (b_j - v_common)``; it converges to the
  mean belt speed (started at the first step's ``b``);
* slow, on every stride, leg k's correction at its own step:
  ``dv_k <- dv_k + a_dv (b_j - v_common - dv_k)``; it converges to belt k's
  deviation from the common speed: positive for the fast belt, negative for
  the slow one, 0 on tied belts.

The controller sees recalibrated proprioception (eq. 10),
``omega_hat = omega - r dv_k``, with recalibration fraction ``r`` (0: none,
the release's input; 0.5 and 1 in the paper's Fig. 9). Vision is not
recalibrated. A step uses the correction held before its own update. The
observer knows which leg stands by the order of calls (odd step first: a
stride observes belt 1, then belt 2), kept in its state.

With ``recalibration = 0`` the controller's input is the release's, and the
observer only supplies the common-speed estimate (what the task-error
objective of :mod:`locad_jax.model.components.task_error` reads).
"""

from typing import Annotated, NamedTuple

import jax.numpy as jnp

from ..spec import Spec


class ObserverParams(NamedTuple):
    """Parameters of the belt-speed observer (``Params.observer``)."""

    common_rate: Annotated[float, Spec("a_common, eq. 11: per-step rate of the common belt-speed estimate (fast)", "per step", 0.0, 1.0)] = 0.1
    correction_rate: Annotated[float, Spec("a_dv: per-stride rate of each leg's proprioceptive correction (slow)", "per stride", 0.0, 1.0)] = 0.005
    recalibration: Annotated[float, Spec("fraction of the correction subtracted from proprioception (eq. 10): 0 none, 1 full", "fraction", 0.0, 1.0)] = 0.0


class ObserverState(NamedTuple):
    """State of the observer (one participant).

    Attributes:
      started: () bool, whether a step has been observed (the first sets v_common).
      leg: () int32, belt of the next observed step (0: belt 1, odd step; 1: belt 2).
      v_common: () common belt-speed estimate, positive magnitude (sqrt(g L)).
      correction: (2,) per-leg corrections dv_1, dv_2 (sqrt(g L)); fast belt positive.
    """

    started: jnp.ndarray
    leg: jnp.ndarray
    v_common: jnp.ndarray
    correction: jnp.ndarray


def init(params) -> ObserverState:
    return ObserverState(jnp.asarray(False), jnp.asarray(0, jnp.int32),
                         jnp.asarray(0.0, jnp.float64), jnp.zeros(2, jnp.float64))


def update(state: ObserverState, b, g: ObserverParams) -> ObserverState:
    """The observer after a step whose sensed belt speed is ``b`` (positive magnitude)."""
    k = state.leg
    vc = jnp.where(state.started, state.v_common, b)
    onehot = jnp.arange(2) == k
    dk = jnp.sum(jnp.where(onehot, state.correction, 0.0))
    correction = jnp.where(onehot, dk + g.correction_rate * (b - vc - dk), state.correction)
    return ObserverState(jnp.asarray(True), 1 - k, vc + g.common_rate * (b - vc), correction)


def sense(state: ObserverState, omega, v_lab, g: ObserverParams):
    """One step's sensing: ``(state, omega_hat)`` from proprioception ``omega`` (body /
    stance belt) and vision ``v_lab`` (body / lab): the recalibrated proprioception of
    eq. 10 with the correction held so far, then the observer's update (eq. 11 and the
    slow corrections). The sensing component ``observer`` wraps it."""
    dk = jnp.sum(jnp.where(jnp.arange(2) == state.leg, state.correction, 0.0))
    return update(state, omega - v_lab, g), omega - g.recalibration * dk


def records(state: ObserverState) -> dict:
    """Per-stride records of the observer, after the stride's two steps."""
    return {"proprio_correction": state.correction, "common_speed": state.v_common}
