"""The exoskeleton with an action-to-device delay (device ``exo_delayed``, Supp. Fig. 7).

The device computes its assistance from the previous step's state: at leg
angle ``theta`` of step k it applies the torque the state-dependent
exoskeleton would apply at the phase-matched angle of step k - 1,
``tau(theta * theta_e[k-1] / theta_e[k])`` (phase = angle as a fraction of
the step's end-of-stance angle). That is again a torque triangle, with its
start angle and half-width scaled by ``theta_e[k] / theta_e[k-1]``; when the
step length does not change it equals the undelayed device. Its state is
the previous step's end-of-stance angle (rad), starting at the default
controller's.

The delay's size ``delay`` (in steps, in [0, 1]) interpolates the phase
reference between the current and the previous step,
``theta_ref = delay theta_e[k-1] + (1 - delay) theta_e[k]``, and scales the
triangle by ``theta_e[k] / theta_ref``: 1 (the default) is the one-step delay
above, bitwise; 0 is the undelayed exoskeleton (scale exactly 1). Delays of
more than one step would need more than one remembered step in the state.
"""

from typing import Annotated, NamedTuple

import jax.numpy as jnp

from ....numerics import safe
from ...component import Component
from ...forces import magnitude_active
from ...spec import Spec
from .exoskeleton import Triangle, one_event


class DelayedExoskeleton(NamedTuple):
    """Parameters of the delayed exoskeleton (magnitude 0: none)."""

    magnitude: Annotated[float, Spec("peak torque a (negative resists)", "M g L (body weight x leg length)")] = 0.0
    half_width: Annotated[float, Spec("half-width w of the torque triangle", "rad", lo=1e-9)] = 0.1
    start_angle: Annotated[float, Spec("leg angle q where the torque starts to rise", "rad")] = 0.1
    start_time: Annotated[float, Spec("time t_on from which the torque acts", "time unit sqrt(L/g) (0.311 s)")] = 0.0
    delay: Annotated[float, Spec("size of the delay: weight of the previous step in the phase reference (1: one step, 0: none)", "steps", 0.0, 1.0)] = 1.0


def stance(dev: DelayedExoskeleton, prev_theta_end, theta_end) -> Triangle:
    """Torque triangle of a step with end angle ``theta_end`` after one with ``prev_theta_end``."""
    ref = dev.delay * prev_theta_end + (1.0 - dev.delay) * theta_end
    ok = (ref > 0) & (theta_end > 0)
    s = jnp.where(ok, safe.divide(theta_end, ref), 1.0)
    return Triangle(dev.magnitude, dev.half_width * s, dev.start_angle * s, dev.start_time)


def _stance(prev_theta_end, inputs, params):
    return inputs.theta_end, stance(params.exo_delayed, prev_theta_end, inputs.theta_end)


COMPONENT = Component(
    "exo_delayed", "device", params=DelayedExoskeleton,
    hooks={"stance": _stance},
    init=lambda params, start: jnp.asarray(start.p_default[0]),
    events=one_event, active=magnitude_active,
    doc="the state-dependent exoskeleton acting on the previous step's phase (Supp. Fig. 7)",
)
