"""The learner's objective (slot ``objective``): the cost of a stride.

An objective component's ``cost`` hook gets the stride's per-step outputs
(:class:`~locad_jax.model.hooks.Cost`) and gives the cost ``J`` before
sensory noise. The release's is ``energy_symmetry``,
``J = lambda f_energy + (1 - lambda) 10 f_sym`` with the stride's energy
rate and the squared difference of the two steps' end-of-stance angles;
``energy`` and ``symmetry`` are its two ends. ``task_error``
(:mod:`locad_jax.model.components.task_error`, Fig. 8b-c) is the deviation
from tied-belt kinematics at the observer's common-speed estimate (it needs
the ``observer`` sensing component).
"""

import jax.numpy as jnp

from .. import schedule as sch
from ..component import Component
from ..walker import energy_rate
from . import task_error as _te

SYMMETRY_SCALE = 10.0


def symmetry_cost(theta_end):
    """``f_sym = (theta_e1 - theta_e2)^2`` from (..., 2) end-of-stance angles."""
    return (theta_end[..., 0] - theta_end[..., 1]) ** 2


def stride_cost(step_energy, step_time, theta_end, lambda_energy):
    """``(J, f_energy)`` of the release's objective from per-step (2,) arrays."""
    f_energy = energy_rate(step_energy, step_time)
    return (lambda_energy * f_energy
            + (1.0 - lambda_energy) * SYMMETRY_SCALE * symmetry_cost(theta_end)), f_energy


def _stateless(name, fn, doc):
    return Component(name, "objective",
                     hooks={"cost": lambda state, inputs, params: (state, fn(inputs.outs, params))},
                     doc=doc)


ENERGY_SYMMETRY = _stateless(
    "energy_symmetry", lambda o, p: stride_cost(o.energy, o.step_time, o.theta_end,
                                                p.lambda_energy)[0],
    "lambda energy rate + (1 - lambda) 10 (theta_e1 - theta_e2)^2 (the release)")
ENERGY = _stateless("energy", lambda o, p: energy_rate(o.energy, o.step_time),
                    "the stride's energy rate")
SYMMETRY = _stateless("symmetry", lambda o, p: SYMMETRY_SCALE * symmetry_cost(o.theta_end),
                      "10 (theta_e1 - theta_e2)^2")
TASK_ERROR = Component(
    "task_error", "objective", params=_te.TaskErrorParams,
    hooks={"cost": lambda state, inputs, params: (state, _te.error(
        inputs.outs, inputs.midstance, inputs.sensing.v_common, params.task_error,
        inputs.stance_time))},
    requires=("observer",),
    doc="kinematic task error at the observer's common-speed estimate (Fig. 8b-c)",
)


def _state_error(state, inputs, params):
    # the odd step reaches mid-stance on belt 2, the even step on belt 1
    t = inputs.outs.t_midstance
    v = jnp.stack([sch.speed(inputs.schedule, t[0], 1), sch.speed(inputs.schedule, t[1], 0)])
    return state, _te.state_error(inputs.midstance, v, inputs.sensing.v_common,
                                  params.state_error)


STATE_ERROR = Component(
    "state_error", "objective", params=_te.StateErrorParams, hooks={"cost": _state_error},
    requires=("observer",),
    doc="the Methods' task error: the mid-stance state against the tied state at the "
        "observer's common-speed estimate (Fig. 8b-c)",
)
