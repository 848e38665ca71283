"""Devices acting on the walker: the state-dependent exoskeleton.

The exoskeleton adds a torque ``tau(theta)`` to the stance dynamics, a
triangle in the leg angle: 0 outside ``(q, q + 2w)``, rising linearly to the
magnitude ``a`` at ``q + w`` (Supp. Fig. 4). It acts from time ``t_on`` on.
New devices slot in here: a torque and its potential in ``theta``.
"""

from typing import NamedTuple

import jax.numpy as jnp


class Exoskeleton(NamedTuple):
    """State-dependent exoskeleton torque (all scalars; magnitude 0: none).

    Attributes:
      magnitude: peak torque ``a`` (non-dimensional, negative resists).
      half_width: half-width ``w`` of the triangle in theta (rad, > 0).
      start_angle: angle ``q`` where the torque starts to rise (rad).
      start_time: time ``t_on`` from which the torque acts.
    """

    magnitude: jnp.ndarray = 0.0
    half_width: jnp.ndarray = 0.1
    start_angle: jnp.ndarray = 0.1
    start_time: jnp.ndarray = 0.0


NO_EXO = Exoskeleton()


def torque(exo: Exoskeleton, theta):
    """Exoskeleton torque at leg angle ``theta`` (while switched on)."""
    r = (theta - exo.start_angle) / exo.half_width
    return exo.magnitude * jnp.clip(1.0 - jnp.abs(r - 1.0), 0.0, None)


def potential(exo: Exoskeleton, theta):
    """Antiderivative of :func:`torque` in theta, 0 below the start angle."""
    r = jnp.clip((theta - exo.start_angle) / exo.half_width, 0.0, 2.0)
    shape = jnp.where(r <= 1.0, 0.5 * r * r, 1.0 - 0.5 * (2.0 - r) ** 2)
    return exo.magnitude * exo.half_width * shape


def kinks(exo: Exoskeleton):
    """Angles where the torque has kinks: (3,)."""
    q, w = exo.start_angle, exo.half_width
    return jnp.stack([q, q + w, q + 2.0 * w])
