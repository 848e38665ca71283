"""One stride of the learner and walker (MODEL.md "Learner and memory").

A pure single-participant function ``stride(carry, noise, ...)`` that
composes the components in the release's order of operations:

1-2. learner proposes the gradient step (trust region)   :mod:`learner`
3-4. memory recalls and steps toward its controller      :mod:`memory`
5.   new controller ``p_good`` and the one tried ``p_try``; the
     explicit-feedback module, when on, corrects the command walked
     (never the learner's ``p_try``)                      :mod:`explicit`
6.   two steps: sensing -> controller -> devices -> plant :mod:`sensing`,
     :mod:`controller`, :mod:`devices`, :mod:`walker`
7.   cost of the stride, as sensed                        :mod:`objective`
8-11. learner records the stride and refits              :mod:`learner`
12.  memory formation                                    :mod:`memory`
13.  next context, sensed at the stride's end            :mod:`memory`

:mod:`locad_jax.simulation` scans it over strides.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import constants as C
from . import (controller, explicit, learner, memory, objective, pacing, schedule as sch, sensing,
               swing, walker)
from .config import Config
from .learner import LearnerState
from .memory import MemoryState
from .noise import Noise
from .params import Params


class Carry(NamedTuple):
    """State carried between strides (one participant): the components' states.

    Attributes:
      i: () int32, 0-based index of the next stride.
      t: () time at the start of the next stride (sqrt(L/g)).
      s: (5,) mid-stance state of the walker (theta, omega, y, S, v_sw).
      p_good: (8,) current controller.
      learner: gradient estimate and its window.
      memory: memory slopes and the context for the next stride.
      sensing: state of the sensing path (``()`` for the release's).
      objective: state of the objective (``()`` for the release's).
      devices: tuple of device states, in ``Config.devices`` order.
      swing: state of the swing foot's dynamics (:mod:`locad_jax.swing`).
      explicit: the explicit-feedback module's state (``()`` when it is off).
      last_J: () sensed cost of the last stride (inf before the first).
      prev_t2: () second-half time of the last step (NaN at the start).
      fallen: () bool; fall_stride: () int32, 0-based stride of the fall or -1.
      pacing: state of the pacing component (``()`` without one).
    """

    i: jnp.ndarray
    t: jnp.ndarray
    s: jnp.ndarray
    p_good: jnp.ndarray
    learner: LearnerState
    memory: MemoryState
    sensing: tuple
    objective: tuple
    devices: tuple
    swing: swing.SwingState
    explicit: tuple
    last_J: jnp.ndarray
    prev_t2: jnp.ndarray
    fallen: jnp.ndarray
    fall_stride: jnp.ndarray
    pacing: tuple = ()


def init_carry(schedule: sch.BeltSchedule, config: Config, p_default=None, params=None,
               state=None, t0=0.0) -> Carry:
    """Carry at the start of a run: default controller, empty memory and window.

    ``config`` must be resolved (:func:`locad_jax.config.resolve`) when it has devices.
    """
    params = Params() if params is None else params
    p0 = jnp.asarray(C.DEFAULT_P if p_default is None else p_default, dtype=jnp.float64)
    s0 = jnp.asarray(C.INITIAL_STATE if state is None else state, dtype=jnp.float64)
    t0 = jnp.asarray(t0, dtype=jnp.float64)
    return Carry(
        i=jnp.asarray(0, jnp.int32), t=t0, s=s0, p_good=p0,
        learner=learner.init(config.window),
        memory=memory.init(memory.CONTEXTS[config.context].value(schedule, t0, params)),
        sensing=sensing.REGISTRY[config.sensing].init(params),
        objective=objective.REGISTRY[config.objective].init(params),
        devices=tuple(d.init(getattr(params, d.field), p0) for d in config.device_list),
        swing=swing.init(p0),
        explicit=explicit.init(params.explicit) if config.explicit_feedback else (),
        last_J=jnp.asarray(jnp.inf, jnp.float64), prev_t2=jnp.asarray(jnp.nan, jnp.float64),
        fallen=jnp.asarray(False), fall_stride=jnp.asarray(-1, jnp.int32),
        pacing=() if config.pacing == "none" else pacing.REGISTRY[config.pacing].init(params),
    )


def walk_stride(s, p_try, t, params: Params, z_velocity, schedule, config: Config,
                sense_state, device_states, swing_state):
    """The walker's two steps of a stride with controller ``p_try`` (8,).

    Each step: the sensing path observes, the controller chooses the
    controls, the swing foot lands (:mod:`locad_jax.swing`), the devices
    give their stance forces, the plant steps. The feet's masses are those
    of the stride's start time.

    Returns:
      ``(s_next (5,), outs, sense_state, device_states, swing_state)`` with
      ``outs`` a :class:`~locad_jax.walker.StepOut` of (2,) arrays (odd, even step).
    """
    masses = swing.foot_masses(params.body, t)
    gains = params.gains * params.gain_scaling
    zero = jnp.zeros((), dtype=p_try.dtype)
    noms = (jnp.concatenate([p_try[0:3], jnp.stack([zero, zero])]), p_try[3:8])
    path = sensing.REGISTRY[config.sensing]
    devs = config.device_list
    groups = [getattr(params, d.field) for d in devs]
    outs = []
    for k, odd in enumerate((True, False)):
        v_stance = sch.speed(schedule, t, 0 if odd else 1)
        sense_state, obs = path.observe(sense_state, s, v_stance, z_velocity[k], params)
        extra = [d.feedback(g, st, t, odd) for d, g, st in zip(devs, groups, device_states)
                 if d.feedback is not None]
        u = controller.controls(obs, noms[k], gains, sum(extra[1:], extra[0]) if extra else None)
        m_step = swing.step_masses(masses, odd)
        u, swing_state = swing.land(swing_state, u, m_step[0])
        forces = tuple(d.stance(g, st, u.theta_end) for d, g, st in zip(devs, groups, device_states))
        s, o = walker.step(s, u, t, odd, walker.Environment(schedule, forces, m_step),
                           noms[k][3], config)
        device_states = tuple(d.update(g, st, u.theta_end)
                              for d, g, st in zip(devs, groups, device_states))
        t = o.t_midstance
        outs.append(o)
    outs = jax.tree_util.tree_map(lambda a, b: jnp.stack([a, b]), *outs)
    return s, outs, sense_state, device_states, swing_state


def walk_components(s, p_try, t, params: Params, z_velocity, schedule, config: Config,
                    sense_state, device_states):
    """:func:`walk_stride` from the swing's initial state:
    ``(s_next (5,), outs, sense_state, device_states)``."""
    s, outs, sense_state, device_states, _ = walk_stride(
        s, p_try, t, params, z_velocity, schedule, config, sense_state, device_states,
        swing.init(C.DEFAULT_P))
    return s, outs, sense_state, device_states


def walk(s, p_try, t, params: Params, z_velocity, schedule, config: Config):
    """One stride's two steps from fresh sensing and device states: ``(s_next (5,), outs)``."""
    fresh = init_carry(schedule, config, params=params)
    s, outs, _, _, _ = walk_stride(s, p_try, t, params, z_velocity, schedule, config,
                                   fresh.sensing, fresh.devices, fresh.swing)
    return s, outs


def stride(carry: Carry, z: Noise, params: Params, schedule: sch.BeltSchedule, p_default,
           config: Config):
    """One stride. Returns ``(next carry, record dict)`` (records NaN once fallen)."""
    i = carry.i
    # 1-2. Exploration and the learner's gradient step.
    xi = params.exploration * z.explore
    dg = learner.propose(carry.learner, params, config.relax)
    # 3-4. Memory use.
    ctx = memory.CONTEXTS[config.context]
    mu = memory.use(carry.memory, carry.p_good, carry.learner.g, p_default, params,
                    carry.last_J if config.energy_gate else None, ctx.anchor, config.relax)
    # 5. New controller and the one tried.
    p_good = carry.p_good + mu.dm + dg
    pace = None if config.pacing == "none" else pacing.REGISTRY[config.pacing]
    if pace is not None:   # an external cue the walker tracks (e.g. a metronome)
        p_good = p_good + pace.command(carry.pacing, carry.t, p_good, params)
    p_try = p_good + xi
    # 5b. Explicit feedback (in parallel): corrects the command walked, not p_try.
    if config.explicit_feedback:
        p_cmd, ex_corr, ex_on = explicit.command(carry.explicit, params.explicit, p_try, carry.t)
    else:
        p_cmd, ex_corr, ex_on = p_try, jnp.zeros(2, p_try.dtype), jnp.asarray(False)
    # 6. Walk one stride.
    s_next, outs, sense_state, dev_states, swing_state = walk_stride(
        carry.s, p_cmd, carry.t, params, z.velocity, schedule, config, carry.sensing, carry.devices,
        carry.swing)
    ex_state = explicit.update(carry.explicit, outs.theta_end) if config.explicit_feedback else ()
    # 7. Cost, as sensed.
    obj = objective.REGISTRY[config.objective]
    sensed = (objective.Sensed(outs.state_next, sense_state),) if obj.sensed else ()
    obj_state, J_true = obj.cost(carry.objective, outs, params, *sensed)
    J = objective.sensed(J_true, z.energy_mult, z.energy_add, params)
    fell = outs.fallen[0] | outs.fallen[1] | ~jnp.all(jnp.isfinite(s_next)) | ~jnp.isfinite(J)
    stop = carry.fallen | fell
    # 8-11. The learner records the stride and refits (a fallen walker's window is kept).
    learn, _ = learner.update(carry.learner, i, carry.s, p_try, s_next, J, stop, params, config)
    # 12. Memory formation.
    mem = memory.form(carry.memory, mu, i, p_good, J, p_default, params,
                      config.memory_derivative == "exact", relax=config.relax)
    # 13. Next context, sensed at the stride's end.
    t_end = outs.t_midstance[1]
    mem = mem._replace(c=memory.sense_context(ctx.value(schedule, t_end, params), z.context, params))

    new = Carry(
        i=i + 1, t=t_end, s=s_next, p_good=p_good, learner=learn, memory=mem,
        sensing=sense_state, objective=obj_state, devices=dev_states, swing=swing_state,
        explicit=ex_state, last_J=J,
        prev_t2=outs.second_half_time[1], fallen=carry.fallen, fall_stride=carry.fall_stride,
        pacing=carry.pacing if pace is None else pace.update(carry.pacing, outs, params),
    )
    new = jax.tree_util.tree_map(lambda n, o: jnp.where(stop, o, n), new, carry)
    new = new._replace(i=i + 1, learner=new.learner._replace(window=learn.window), fallen=stop,
                       fall_stride=jnp.where(~carry.fallen & fell, i, carry.fall_stride))

    stance = jnp.stack([carry.prev_t2 + outs.first_half_time[0],
                        outs.second_half_time[0] + outs.first_half_time[1]])
    rec = dict(
        t_start=carry.t, t_end=t_end, context=carry.memory.c, state=carry.s, p_good=p_good,
        p_try=p_try, J=J, f_energy=objective.energy_rate(outs.energy, outs.step_time),
        grad=learn.g, memory_M=mem.M, memory_e=mem.e,
        memory_cos=jnp.where(mu.cos_defined, mu.cos, jnp.nan),
        v_belt=sch.speeds(schedule, carry.t), theta_end=outs.theta_end, push_off=outs.push_off,
        step_time=outs.step_time, first_half_time=outs.first_half_time, stance_time=stance,
        step_energy=outs.energy, work_pushoff=outs.work_pushoff,
        work_heelstrike=outs.work_heelstrike, foot_mass=swing.foot_masses(params.body, carry.t),
        explicit_correction=ex_corr, explicit_on=ex_on.astype(p_try.dtype),
        **sensing.REGISTRY[config.sensing].records(sense_state),
    )
    for d in config.device_list:
        if d.records is not None:
            rec.update(d.records(getattr(params, d.field), carry.devices[config.devices.index(d.name)],
                                 outs, carry.t, t_end))
    if "impulse_phase" in config.record:
        rec.setdefault("impulse_phase", jnp.full((), jnp.nan))
    rec = {k: jnp.where(stop, jnp.nan, v) for k, v in rec.items() if k in config.record}
    if "fallen" in config.record:
        rec["fallen"] = stop
    return new, rec
