"""A user's own component, written outside the package: a constant stance torque that
acts from a start time. One module; its last line registers it."""

from typing import Annotated, NamedTuple

import jax.numpy as jnp

import locad_jax as lj


class ConstantTorque(NamedTuple):
    """Parameters (group ``constant_torque``; magnitude 0: absent)."""

    magnitude: Annotated[float, lj.Spec("torque on the stance leg (positive: forward)",
                                        "M g L")] = 0.0
    start_time: Annotated[float, lj.Spec("time from which the torque acts", "sqrt(L/g)")] = 0.0


class Force(NamedTuple):
    """The stance force (locad_jax.forces)."""

    magnitude: jnp.ndarray
    switch_on: jnp.ndarray

    def torque(self, theta):
        return self.magnitude * jnp.ones_like(theta)

    def potential(self, theta):
        return self.magnitude * theta

    def kinks(self):
        return lj.forces.no_kinks()

    def next_impulse(self, t):
        return lj.forces.no_impulse(t)


def _stance(state, inputs, params):
    g = params.constant_torque
    return state, Force(g.magnitude, g.start_time)


COMPONENT = lj.Component("constant_torque", "device", params=ConstantTorque,
                         hooks={"stance": _stance}, events=lambda group: 1,
                         active=lj.forces.magnitude_active, doc="a constant stance torque from a time")

lj.register(COMPONENT)
