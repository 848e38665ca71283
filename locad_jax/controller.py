"""The stabilizing step-to-step feedback controller (paper eq. 1).

Controls of a step: the end-of-stance leg angle and the push-off impulse,
``u = u_nominal + K (s - s_nominal)`` with the mid-stance errors below. The
sensorimotor path (what the controller senses) is this module's
extension point: sensed errors are computed in :func:`errors`.
"""

import jax.numpy as jnp

from . import constants as C


def errors(state, nominals, v_belt, velocity_noise):
    """Sensed mid-stance errors (d_omega, d_y, d_S, d_vfoot): shape (4,).

    Args:
      state: (5,) mid-stance state (theta, omega, y, S, v_sw).
      nominals: (5,) (theta_end_n, omega_n, P_n, y_n, S_n).
      v_belt: speed of the stance belt at mid-stance.
      velocity_noise: sensory noise added to the speed error (scaled).
    """
    theta, omega, y, S = state[0], state[1], state[2], state[3]
    d_omega = omega - nominals[1] + velocity_noise
    d_y = jnp.sin(theta) + y - nominals[3]
    d_S = S - nominals[4]
    d_lab = (omega + v_belt) - (nominals[1] + C.VFOOT_NOMINAL)
    return jnp.stack([d_omega, d_y, d_S, d_lab - d_omega])


def controls(state, nominals, v_belt, gains, velocity_noise):
    """End-of-stance angle (capped at 0.95 pi/4) and push-off impulse."""
    d = errors(state, nominals, v_belt, velocity_noise)
    theta_e = jnp.minimum(nominals[0] + jnp.dot(gains[0], d), C.THETA_END_CAP)
    P = nominals[2] + jnp.dot(gains[1], d)
    return theta_e, P
