"""The sensing path: what the controller senses of the walker's true state.

A sensing path is registered by name (``Config.sensing``) as a
:class:`Sensing`: ``init(params) -> state`` and ``observe(state, s, v_belt,
z, params) -> (state, Observation)``, called once per step at mid-stance.
The release's path is the identity plus velocity noise; an observer with its
own state is ``observer`` (:mod:`locad_jax.observer`, eqs. 10-11: the
common belt-speed estimate and proprioceptive realignment). A path's
``records(state)`` gives its per-stride records (after the stride's steps).
"""

from typing import Callable, NamedTuple

import jax.numpy as jnp

from . import observer as _obs


class Observation(NamedTuple):
    """What the controller sees at mid-stance (scalars, non-dimensional).

    Attributes:
      state: (5,) mid-stance state (theta, omega, y, S, v_sw) used for the
        position and integral errors.
      omega: sensed stance speed relative to the stance belt (proprioception).
      v_lab: sensed body speed in the lab frame (vision): omega + belt speed.
    """

    state: jnp.ndarray
    omega: jnp.ndarray
    v_lab: jnp.ndarray


class Sensing(NamedTuple):
    """A registered sensing path (static)."""

    name: str
    init: Callable
    observe: Callable
    records: Callable = lambda state: {}


def _velocity_noise(state, s, v_belt, z, params):
    """The release: true state, with ``velocity_noise * z`` added to the belt-frame speed."""
    return state, Observation(s, s[1] + params.velocity_noise * z, s[1] + v_belt)


VELOCITY_NOISE = Sensing("velocity_noise", lambda params: (), _velocity_noise)


def _observer(state, s, v_belt, z, params):
    """The release's noisy proprioception through the belt-speed observer (eqs. 10-11)."""
    omega = s[1] + params.velocity_noise * z    # proprioception: body / stance belt
    v_lab = s[1] + v_belt                       # vision: body / lab
    state, omega_hat = _obs.sense(state, omega, v_lab, params.observer)
    return state, Observation(s, omega_hat, v_lab)


OBSERVER = Sensing("observer", _obs.init, _observer, _obs.records)

#: Registered sensing paths.
REGISTRY = {s.name: s for s in (VELOCITY_NOISE, OBSERVER)}
