"""The sensing path (slot ``sensing``): what the controller senses of the walker's state.

A sensing component's ``observe`` hook is called once per step at mid-stance
and gives an :class:`~locad_jax.model.hooks.Observation`. The release's path
(``velocity_noise``) is the identity plus velocity noise; the belt-speed
observer of eqs. 10-11 (``observer``, :mod:`locad_jax.model.components.observer`)
carries its own state.
"""

from ..component import Column, Component, Record
from ..hooks import Observation
from . import observer as _obs


def _velocity_noise(state, inputs, params):
    """The release: true state, with ``velocity_noise * z`` added to the belt-frame speed."""
    s = inputs.s
    return state, Observation(s, s[1] + params.velocity_noise * inputs.z, s[1] + inputs.v_belt)


def _observer(state, inputs, params):
    """The release's noisy proprioception through the belt-speed observer (eqs. 10-11)."""
    s = inputs.s
    omega = s[1] + params.velocity_noise * inputs.z    # proprioception: body / stance belt
    v_lab = s[1] + inputs.v_belt                       # vision: body / lab
    state, omega_hat = _obs.sense(state, omega, v_lab, params.observer)
    return state, Observation(s, omega_hat, v_lab)


def _observer_records(state, inputs, params):
    return state, _obs.records(state)


_SPEED = "non-dim (sqrt(g L)), belt speed magnitude"

VELOCITY_NOISE = Component("velocity_noise", "sensing", hooks={"observe": _velocity_noise},
                           doc="the true state, with noise on the sensed stance speed (the release)")
OBSERVER = Component(
    "observer", "sensing", params=_obs.ObserverParams,
    hooks={"observe": _observer, "record": _observer_records},
    init=lambda params, start: _obs.init(params),
    records=(
        Record("proprio_correction", (2,), "sqrt(g L)", "the observer's per-leg "
               "proprioceptive corrections after the stride (eqs. 10-11)", (
                   Column("proprio_correction_1", "observer experiments: leg 1's proprioceptive "
                          "correction dv_1 after the stride (eqs. 10-11), belt 1's sensed speed "
                          "magnitude minus the common estimate: positive on the faster belt; the "
                          "controller sees omega - recalibration * dv_1", _SPEED),
                   Column("proprio_correction_2", "as proprio_correction_1, for leg 2 (belt 2)",
                          _SPEED))),
        Record("common_speed", (), "sqrt(g L)", "the observer's common belt-speed estimate "
               "after the stride (eq. 11)", (
                   Column("common_speed_estimate", "observer experiments: the common belt-speed "
                          "estimate v_common of eq. 11 after the stride (positive: the "
                          "treadmill's speed magnitude)", _SPEED),)),
    ),
    doc="belt-speed observer, eqs. 10-11: the common speed and per-leg recalibration",
)
