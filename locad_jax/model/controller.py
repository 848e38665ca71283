"""The stabilizing step-to-step feedback controller (paper eq. 1).

Controls of a step: the end-of-stance leg angle and the push-off impulse,
``u = u_nominal + K (s - s_nominal)``, from what the sensing path
observes (:class:`locad_jax.model.hooks.Observation`). The plant
(:mod:`locad_jax.model.walker`) takes the controls and knows nothing of who chose
them.
"""

from typing import NamedTuple

import jax.numpy as jnp

from ..numerics import trig
from . import constants as C
from .hooks import Observation


class Controls(NamedTuple):
    """Controls of one step (scalars)."""

    theta_end: jnp.ndarray   # end-of-stance leg angle (rad), capped at 0.95 pi/4
    push_off: jnp.ndarray    # push-off impulse P (non-dimensional)


def errors(obs: Observation, nominals, vfoot_nominal=C.VFOOT_NOMINAL):
    """Sensed mid-stance errors (d_omega, d_y, d_S, d_vfoot): shape (4,).

    Args:
      obs: the observation at mid-stance.
      nominals: (5,) (theta_end_n, omega_n, P_n, y_n, S_n).
      vfoot_nominal: () the nominal stance-belt speed (``Params.vfoot_nominal``).
    """
    theta, y, S = obs.state[0], obs.state[2], obs.state[3]
    d_omega = obs.omega - nominals[1]
    d_y = trig.sin(theta) + y - nominals[3]
    d_S = S - nominals[4]
    d_lab = obs.v_lab - (nominals[1] + vfoot_nominal)
    return jnp.stack([d_omega, d_y, d_S, d_lab - d_omega])


def controls(obs: Observation, nominals, gains, extra=None,
             vfoot_nominal=C.VFOOT_NOMINAL) -> Controls:
    """Feedback law with (2, 4) ``gains`` (rows theta_end, P).

    ``extra``: optional (2,) feedback on further input states (a device's,
    e.g. the periodic exoskeleton's impulse phase), added to (theta_end, P)
    before the cap; None (the release) adds nothing.
    """
    d = errors(obs, nominals, vfoot_nominal)
    theta_e = nominals[0] + jnp.dot(gains[0], d)
    P = nominals[2] + jnp.dot(gains[1], d)
    if extra is not None:
        theta_e, P = theta_e + extra[0], P + extra[1]
    return Controls(jnp.minimum(theta_e, C.THETA_END_CAP), P)
