"""Kinematic task error (paper Fig. 8b-c): deviation from tied-belt kinematics at the sensed speed.

Methods ("Comparison with reducing kinematic task error"): the nervous
system takes tied-belt walking as the normal state of affairs; it estimates
a common belt speed ``v_common`` from vision and proprioception (eq. 11, the
observer of :mod:`locad_jax.model.components.observer`), recalls the kinematics of tied-belt
walking at that speed from memory, and the task error is the deviation of
the sensed kinematics from them. The learner minimises a weighted square of
it (objective component ``task_error``, sensing component ``observer``).

The paper does not list the kinematics or the weights. Here the kinematics
of each step k of a stride are (``FEATURES``):

* ``midstance_speed``: the proprioceptively sensed body speed relative to
  the stance belt at the mid-stance the step reaches (``omega``, the body
  mid-stance state the paper names);
* ``step_length``: ``2 |sin theta_end|`` (leg lengths);
* ``step_time``: mid-stance to mid-stance (sqrt(L/g)).

The memory of tied-belt walking is :data:`TIED_KINEMATICS` at the speeds
:data:`TIED_SPEEDS` (positive magnitudes, sqrt(g L)): the steady state of
the default controller (``p`` default, no learning, no exploration) walking
on tied belts, computed by :func:`locad_jax.population.gait.tied_kinematics`
(a test checks the table against it); between speeds it is interpolated
linearly, beyond the table
held at the ends. The cost is

    J = scale * mean_k  sum_f  w_f ((x_kf - x*_f(v_common)) / x*_f(v_common))^2

relative errors, so that the weights ``w_f`` compare unlike units.
"""

from typing import Annotated, NamedTuple

import jax.numpy as jnp
import numpy as np

from ..spec import Spec

FEATURES = ("midstance_speed", "step_length", "step_time")

#: Tied-belt speeds of the memory (positive magnitudes, sqrt(g L)): 0.46 to 1.98 m/s
#: (the default controller falls at 0.10).
TIED_SPEEDS = np.round(np.arange(0.15, 0.651, 0.05), 10)

#: Steady tied-belt kinematics of the default controller at :data:`TIED_SPEEDS`, one row
#: per speed, columns :data:`FEATURES` (see :func:`locad_jax.population.gait.tied_kinematics`).
TIED_KINEMATICS = np.array([
    [0.0999043232566760, 0.4944685977714393, 3.2964573184763140],
    [0.1528851956926538, 0.5344461189695291, 2.6722305948476330],
    [0.2056982458668225, 0.5727284391875190, 2.2909137567501150],
    [0.2582858592836268, 0.6094459995833625, 2.0314866652771570],
    [0.3107517457473365, 0.6447197282507928, 1.8420563664308250],
    [0.3631969502519231, 0.6786428472428108, 1.6966071170313630],
    [0.4156983585281221, 0.7112876590930550, 1.5806392189678890],
    [0.4683112664624041, 0.7427126179134558, 1.4854254006805550],
    [0.5210743665517354, 0.7729665297771898, 1.4053956491094370],
    [0.5740162010344154, 0.8020904686321150, 1.3368203368898150],
    [0.6271689077963039, 0.8301259133968886, 1.2770960566208200],
])


class TaskErrorParams(NamedTuple):
    """Weights of the kinematic task error (``Params.task_error``)."""

    weight_speed: Annotated[float, Spec("weight of the relative error of the mid-stance speed relative to the stance belt", "", lo=0.0)] = 1.0
    weight_length: Annotated[float, Spec("weight of the relative error of the step length", "", lo=0.0)] = 1.0
    weight_time: Annotated[float, Spec("weight of the relative error of the step time", "", lo=0.0)] = 1.0
    scale: Annotated[float, Spec("factor on the weighted squared relative error (cost units)", "cost units", lo=0.0)] = 10.0


def features(outs, midstance):
    """(2, 3) sensed kinematics of the stride's odd and even step (columns :data:`FEATURES`)."""
    return jnp.stack([midstance[:, 1], 2.0 * jnp.abs(jnp.sin(outs.theta_end)), outs.step_time],
                     axis=-1)


def expected(v_common):
    """(3,) tied-belt kinematics recalled at speed ``v_common`` (positive magnitude)."""
    table = jnp.asarray(TIED_KINEMATICS)
    return jnp.stack([jnp.interp(v_common, jnp.asarray(TIED_SPEEDS), table[:, f])
                      for f in range(len(FEATURES))])


def error(outs, midstance, v_common, g: TaskErrorParams):
    """The task error ``J`` of a stride (see the module's docstring)."""
    ref = expected(v_common)[None, :]
    rel = (features(outs, midstance) - ref) / ref
    w = jnp.stack([g.weight_speed, g.weight_length, g.weight_time])[None, :]
    return g.scale * jnp.mean(jnp.sum(w * rel * rel, axis=-1))
