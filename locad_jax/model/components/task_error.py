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

relative errors, so that the weights ``w_f`` compare unlike units. A fourth
term, weight ``weight_stance_time`` (0 by default), is eq. 9's step time: the
stance time of each leg on its belt (heel strike to push-off), against the
tied step time (in this model's tied steady walking a leg's stance lasts one
step: there is no double support).

**The Methods' state** (objective ``state_error``, group ``state_error``):
"E = s_hat_common - s_bar", the body's mid-stance state against the state
memory predicts at the common speed. The state is the one the Methods name
("the forward position in the lab frame, the forward velocity in the belt and
the lab frame, and the running sum ... of the forward position"),
:data:`STATE_FEATURES`, at the mid-stance each step reaches; the prediction
is :data:`TIED_STATES`, the default controller's steady tied walking at
:data:`TIED_SPEEDS`, per step (odd, even), interpolated like the kinematics.
The errors are absolute (the state is non-dimensional, and its position and
running sum are near 0, where relative errors are undefined)::

    J = scale * mean_k  sum_c  w_c (s_kc - s*_kc(v_common))^2
"""

from typing import Annotated, NamedTuple

import jax.numpy as jnp
import numpy as np

from ...numerics import trig
from ..spec import Spec

FEATURES = ("midstance_speed", "step_length", "step_time")
#: Components of the mid-stance state of the Methods' task error (non-dimensional): the
#: forward position in the lab frame (y), the forward velocity relative to the stance
#: belt (omega) and to the lab (omega + v_belt), the running sum of the position (S).
STATE_FEATURES = ("position", "belt_speed", "lab_speed", "integral")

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


#: Steady tied-belt mid-stance states of the default controller at :data:`TIED_SPEEDS`
#: (speed, odd/even step, :data:`STATE_FEATURES`), from
#: :func:`locad_jax.population.gait.tied_states` with 400 strides (the running sum settles
#: slowly; a test checks the table against it).
TIED_STATES = np.array([
    [[-5.8450766393658427e-08, 9.9904201149543292e-02, -5.0095798850456702e-02, -2.2263593975372737e+00],
     [1.9497032766047084e-08, 9.9904445363808464e-02, -5.0095554636191530e-02, -2.2263593390865060e+00]],
    [[-5.3288339574297794e-08, 1.5288511403091556e-01, -4.7114885969084447e-02, -1.1691614796439713e+00],
     [1.4334604392374217e-08, 1.5288527735439209e-01, -4.7114722645607926e-02, -1.1691614263556320e+00]],
    [[-4.7506403366703864e-08, 2.0569817975316088e-01, -4.4301820246839124e-02, -4.6775814994376314e-01],
     [8.5526679627356827e-09, 2.0569831198048472e-01, -4.4301688019515284e-02, -4.6775810243736016e-01]],
    [[-4.2758759033478810e-08, 2.5828580186952704e-01, -4.1714198130472946e-02, -8.2897625711880585e-02],
     [3.8050249062671071e-09, 2.5828591669751194e-01, -4.1714083302488048e-02, -8.2897582953120677e-02]],
    [[-3.8953735737035089e-08, 3.1075169458161167e-01, -3.9248305418388307e-02, -4.2608094642532079e-08],
     [7.7715611723760958e-16, 3.1075179691306126e-01, -3.9248203086938716e-02, -3.6543588653759643e-09]],
    [[-3.5858602809302198e-08, 3.6319690423248546e-01, -3.6803095767514560e-02, -2.1121638289302372e-01],
     [-3.0951322060879249e-09, 3.6319699573573899e-01, -3.6803004264261030e-02, -2.1121634703442094e-01]],
    [[-3.3282820610658348e-08, 4.1569831135102825e-01, -3.4301688648971762e-02, -7.1078905271896597e-01],
     [-5.6709140161537164e-09, 4.1569839215542187e-01, -3.4301607844578141e-02, -7.1078901943614503e-01]],
    [[-3.1088038421334119e-08, 4.6831129093979340e-01, -3.1688709060206599e-02, -1.4936371398413260e+00],
     [-7.8657017565930687e-09, 4.6831136026884079e-01, -3.1688639731159207e-02, -1.4936371087532927e+00]],
    [[-2.9175120319635539e-08, 5.2107514271916089e-01, -2.8924857280839156e-02, -2.5548667813395589e+00],
     [-9.7783795505179683e-09, 5.2107519914557454e-01, -2.8924800854425503e-02, -2.5548667521642034e+00]],
    [[-2.7469704622085089e-08, 5.7401755880742078e-01, -2.5982441192579198e-02, -3.8895833581365187e+00],
     [-1.1476982419988957e-08, 5.7401760034346661e-01, -2.5982399656533373e-02, -3.8895833306597662e+00]],
    [[-2.6326538060672533e-08, 6.2715782969615519e-01, -2.2842170303844833e-02, -5.4928132395977034e+00],
     [-1.3437358226120466e-08, 6.2715785380008093e-01, -2.2842146199919089e-02, -5.4928132140813268e+00]],
])


class TaskErrorParams(NamedTuple):
    """Weights of the kinematic task error (``Params.task_error``)."""

    weight_speed: Annotated[float, Spec("weight of the relative error of the mid-stance speed relative to the stance belt", "", lo=0.0)] = 1.0
    weight_length: Annotated[float, Spec("weight of the relative error of the step length", "", lo=0.0)] = 1.0
    weight_time: Annotated[float, Spec("weight of the relative error of the step time", "", lo=0.0)] = 1.0
    scale: Annotated[float, Spec("factor on the weighted squared relative error (cost units)", "cost units", lo=0.0)] = 10.0
    weight_stance_time: Annotated[float, Spec("weight of the relative error of each leg's stance time (eq. 9's step time) against the tied step time", "", lo=0.0)] = 0.0


class StateErrorParams(NamedTuple):
    """Weights of the Methods' mid-stance state task error (``Params.state_error``)."""

    weight_position: Annotated[float, Spec("weight of the squared error of the forward position in the lab frame", "per leg length^2", lo=0.0)] = 1.0
    weight_belt_speed: Annotated[float, Spec("weight of the squared error of the forward velocity relative to the stance belt", "per (g L)", lo=0.0)] = 1.0
    weight_lab_speed: Annotated[float, Spec("weight of the squared error of the forward velocity in the lab frame", "per (g L)", lo=0.0)] = 1.0
    weight_integral: Annotated[float, Spec("weight of the squared error of the running sum of the forward position", "per leg length^2", lo=0.0)] = 1.0
    scale: Annotated[float, Spec("factor on the weighted squared state error (cost units)", "cost units", lo=0.0)] = 1.0


def features(outs, midstance):
    """(2, 3) sensed kinematics of the stride's odd and even step (columns :data:`FEATURES`)."""
    return jnp.stack([midstance[:, 1], 2.0 * jnp.abs(trig.sin(outs.theta_end)), outs.step_time],
                     axis=-1)


def expected(v_common):
    """(3,) tied-belt kinematics recalled at speed ``v_common`` (positive magnitude)."""
    table = jnp.asarray(TIED_KINEMATICS)
    return jnp.stack([jnp.interp(v_common, jnp.asarray(TIED_SPEEDS), table[:, f])
                      for f in range(len(FEATURES))])


def error(outs, midstance, v_common, g: TaskErrorParams, stance_time=None):
    """The task error ``J`` of a stride (see the module's docstring); ``stance_time``
    (2,): the stance times on belt 1 and belt 2 (the odd and the even step's legs)."""
    ref = expected(v_common)[None, :]
    rel = (features(outs, midstance) - ref) / ref
    w = jnp.stack([g.weight_speed, g.weight_length, g.weight_time])[None, :]
    J = g.scale * jnp.mean(jnp.sum(w * rel * rel, axis=-1))
    if stance_time is None:
        return J
    rel_stance = (stance_time - ref[:, 2]) / ref[:, 2]
    return J + g.scale * jnp.mean(jnp.where(g.weight_stance_time > 0,
                                            g.weight_stance_time * rel_stance ** 2, 0.0))


def state_features(midstance, v_belts):
    """(2, 4) mid-stance states (columns :data:`STATE_FEATURES`) the odd and the even step
    reach; ``v_belts`` (2,): the new stance belt's speed at each (belt 2, then belt 1)."""
    return jnp.stack([midstance[:, 2], midstance[:, 1], midstance[:, 1] + v_belts,
                      midstance[:, 3]], axis=-1)


def expected_state(v_common):
    """(2, 4) mid-stance states recalled at speed ``v_common`` for the odd and even step."""
    table = jnp.asarray(TIED_STATES)
    return jnp.stack([jnp.stack([jnp.interp(v_common, jnp.asarray(TIED_SPEEDS), table[:, k, c])
                                 for c in range(len(STATE_FEATURES))]) for k in range(2)])


def state_error(midstance, v_belts, v_common, g: StateErrorParams):
    """The Methods' task error ``J`` of a stride (module docstring)."""
    e = state_features(midstance, v_belts) - expected_state(v_common)
    w = jnp.stack([g.weight_position, g.weight_belt_speed, g.weight_lab_speed,
                   g.weight_integral])[None, :]
    return g.scale * jnp.mean(jnp.sum(w * e * e, axis=-1))
