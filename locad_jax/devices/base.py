"""The device protocol: what a device adds to the walker's stance.

A device is registered by name (:data:`locad_jax.devices.REGISTRY`) as a
:class:`Device`: its parameters are a group of the parameter tree
(``Params.<field>``), it carries a state from step to step, and for each
step it returns a *stance force*, a NamedTuple with

* ``torque(theta)``: torque on the stance leg at leg angle ``theta`` (rad),
  non-dimensional, while switched on;
* ``potential(theta)``: its antiderivative in ``theta`` (the half step's
  closed-form speed needs it);
* ``kinks()``: (k,) angles where the torque is not smooth (the quadrature
  splits there); k is static;
* ``switch_on``: () time from which the force acts (an event of the half
  step, like a belt-schedule knot);
* optionally ``next_impulse(t) -> (time, size)``: the first instantaneous
  impulse strictly after time ``t`` (time ``inf``: none) and the jump it
  adds to the stance angular speed, ``omega -> omega + size`` (another
  event of the half step; :mod:`locad_jax.devices.periodic`).

The half step handles any number of such forces with no special cases.
"""

from typing import Callable, NamedTuple

import numpy as np


class Device(NamedTuple):
    """A registered device (static: hashable).

    Attributes:
      name: registry name (``Config.devices`` lists the ones in use).
      field: the ``Params`` field holding its parameter group.
      active: ``group -> bool`` on concrete values: whether the device acts
        at all (an inactive device is left out of the computation).
      init: ``(group, p_default (8,)) -> state`` at the start of a run.
      stance: ``(group, state, theta_end) -> force`` for one step, given
        the step's end-of-stance angle chosen by the controller.
      update: ``(group, state, theta_end) -> state`` after the step.
      events: optional ``group -> int`` on concrete values: events the
        device adds to a half step (None: 1, its switch-on).
      feedback: optional ``(group, state, t, step_odd) -> (2,)``: the
        device's extra input to the controller, added to the step's
        (theta_end, P) before the cap (None: none).
      records: optional ``(group, state, outs, t_start, t_end) -> dict``:
        per-stride records of the device (names in ``config.RECORD_FIELDS``).
    """

    name: str
    field: str
    active: Callable
    init: Callable
    stance: Callable
    update: Callable
    events: Callable | None = None
    feedback: Callable | None = None
    records: Callable | None = None


def magnitude_active(group) -> bool:
    """``Device.active`` of a group whose ``magnitude`` 0 means absent (concrete values)."""
    return bool(np.any(np.asarray(group.magnitude) != 0))
