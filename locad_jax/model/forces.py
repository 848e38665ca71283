"""Stance forces: what a device adds to the walker's stance during one step.

A device's ``stance`` hook returns a *stance force*, any pytree (a NamedTuple)
with

* ``torque(theta)``: torque on the stance leg at leg angle ``theta`` (rad),
  non-dimensional (M g L), while switched on;
* ``potential(theta)``: its antiderivative in ``theta`` (the half step's
  closed-form speed needs it);
* ``kinks()``: (k,) angles where the torque is not smooth (the quadrature
  splits there); k is static;
* ``switch_on``: () time from which the force acts (an event of the half
  step, like a belt-schedule knot; ``-inf``: always);
* ``next_impulse(t) -> (time, size)``: the first instantaneous impulse
  strictly after time ``t`` (``inf``: none, :func:`no_impulse`) and the jump
  it adds to the stance angular speed, ``omega -> omega + size`` (another
  event of the half step).

The half step (:mod:`locad_jax.model.halfstep`) handles any number of such
forces with no special cases.
"""

import jax.numpy as jnp
import numpy as np


def no_impulse(t):
    """``next_impulse`` of a force without impulses: ``(inf, 0)``."""
    t = jnp.asarray(t)
    return jnp.full_like(t, jnp.inf), jnp.zeros_like(t)


def no_kinks(dtype=jnp.float64):
    """``kinks()`` of a smooth force: ``(0,)``."""
    return jnp.zeros((0,), dtype=dtype)


def magnitude_active(group) -> bool:
    """``Component.active`` of a group whose ``magnitude`` 0 means absent (concrete values)."""
    return bool(np.any(np.asarray(group.magnitude) != 0))
