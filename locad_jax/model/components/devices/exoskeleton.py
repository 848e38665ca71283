"""The state-dependent exoskeleton (device ``exo``, Supp. Fig. 4): a torque triangle in
the leg angle.

``tau(theta)`` is 0 outside ``(q, q + 2w)``, rising linearly to the
magnitude ``a`` at ``q + w``; it acts from time ``t_on`` on (one event of the
half step: its switch-on).
"""

from typing import Annotated, NamedTuple

import jax.numpy as jnp

from ...component import Component
from ...forces import magnitude_active, no_impulse
from ...spec import Spec


class Exoskeleton(NamedTuple):
    """State-dependent exoskeleton parameters (magnitude 0: none)."""

    magnitude: Annotated[float, Spec("peak torque a (negative resists)", "M g L (body weight x leg length)")] = 0.0
    half_width: Annotated[float, Spec("half-width w of the torque triangle", "rad", lo=1e-9)] = 0.1
    start_angle: Annotated[float, Spec("leg angle q where the torque starts to rise", "rad")] = 0.1
    start_time: Annotated[float, Spec("time t_on from which the torque acts", "time unit sqrt(L/g) (0.311 s)")] = 0.0


NO_EXO = Exoskeleton()


class Triangle(NamedTuple):
    """Stance force of a torque triangle (see :mod:`locad_jax.model.forces`); scalars."""

    magnitude: jnp.ndarray
    half_width: jnp.ndarray
    start_angle: jnp.ndarray
    switch_on: jnp.ndarray

    def torque(self, theta):
        r = (theta - self.start_angle) / self.half_width
        return self.magnitude * jnp.clip(1.0 - jnp.abs(r - 1.0), 0.0, None)

    def potential(self, theta):
        """Antiderivative of :meth:`torque` in theta, 0 below the start angle."""
        r = jnp.clip((theta - self.start_angle) / self.half_width, 0.0, 2.0)
        shape = jnp.where(r <= 1.0, 0.5 * r * r, 1.0 - 0.5 * (2.0 - r) ** 2)
        return self.magnitude * self.half_width * shape

    def kinks(self):
        q, w = self.start_angle, self.half_width
        return jnp.stack([q, q + w, q + 2.0 * w])

    def next_impulse(self, t):
        return no_impulse(t)


def triangle(exo: Exoskeleton) -> Triangle:
    """The exoskeleton's stance force."""
    return Triangle(exo.magnitude, exo.half_width, exo.start_angle, exo.start_time)


def one_event(group) -> int:
    """``Component.events`` of a device with one event per half step: its switch-on."""
    return 1


COMPONENT = Component(
    "exo", "device", params=Exoskeleton,
    hooks={"stance": lambda state, inputs, params: (state, triangle(params.exo))},
    events=one_event, active=magnitude_active,
    doc="state-dependent exoskeleton: a torque triangle in the leg angle (Supp. Fig. 4)",
)
