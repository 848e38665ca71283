"""One stride of the learner and walker: the selected components in the model's order.

A pure single-participant function ``stride(carry, noise, ...)``; each step
calls a hook of the component(s) selected in one slot
(:mod:`locad_jax.model.component`, inputs :mod:`locad_jax.model.hooks`):

1-2.  ``learner.propose``: the gradient step (trust region)
3-4.  ``memory.recall``: the step toward the remembered controller
5.    ``pacing.command``: cues the walker tracks change ``p_good``; the
      controller tried is ``p_try = p_good + exploration``; ``device.tune``: a
      device with controls of its own in the learner's takes its step and exploration
5b.   ``command.command``: modules in parallel (explicit feedback) change
      the command walked and (an option) what the learner records as tried
6.    two steps, each: ``sensing.observe`` -> ``device.feedback`` ->
      controller (:mod:`locad_jax.model.controller`) -> ``swing.land`` ->
      ``device.stance`` -> plant (:mod:`locad_jax.model.walker`)
7.    ``objective.cost``, then the sensed cost (sensory noise)
8-11. ``learner.update``: the window and the refit (with the devices'
      ``learner_state`` entries appended to the state, their tuned controls to p)
12-13. ``memory.update``: memory formation; the next context, sensed
      ``pacing.update``, ``command.update``; every ``record`` hook

A fall (speed squared reaching 0 before an event, or a non-finite state)
freezes the carry with ``jnp.where`` and NaNs the records; no other
participant is affected. :mod:`locad_jax.population.core` scans the stride
over strides.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import constants as C
from . import controller, records as rec_mod, schedule as sch, walker
from .component import Start
from .config import Config
from .hooks import (AfterStride, Command, Cost, Feedback, Land, Learn, LearnerInput, Observe,
                    Pace, Propose, Recall, RecordInputs, Remember, Sense, Stance, Tune)
from .noise import Noise
from .params import Params

#: Entries of the walker's controller p (the devices' tuned controls come after them).
N_P = 8


class Carry(NamedTuple):
    """State carried between strides (one participant).

    Attributes:
      i: () int32, 0-based index of the next stride.
      t: () time at the start of the next stride (sqrt(L/g)).
      s: (5,) mid-stance state of the walker (theta, omega, y, S, v_sw).
      p_good: (8,) current controller.
      states: ``{component name: state}`` of the selected components.
      last_J: () sensed cost of the last stride (inf before the first).
      prev_t2: () second-half time of the last step (NaN at the start).
      fallen: () bool; fall_stride: () int32, 0-based stride of the fall or -1.
      fall_cause: () int32, why it fell (:data:`FALL_CAUSES`; 0: it has not).

    Once fallen, ``t`` and ``s`` stay those at the start of the stride it fell in.
    """

    i: jnp.ndarray
    t: jnp.ndarray
    s: jnp.ndarray
    p_good: jnp.ndarray
    states: dict
    last_J: jnp.ndarray
    prev_t2: jnp.ndarray
    fallen: jnp.ndarray
    fall_stride: jnp.ndarray
    fall_cause: jnp.ndarray


#: Why a walker fell, by :attr:`Carry.fall_cause` code.
FALL_CAUSES = {
    0: "",
    1: "stalled in the stride's first step (on belt 1): the body's speed reached zero "
       "before the next event, so it could not vault over the stance leg",
    2: "stalled in the stride's second step (on belt 2): the body's speed reached zero "
       "before the next event, so it could not vault over the stance leg",
    3: "the state became non-finite",
    4: "the cost became non-finite",
    5: "its centre of mass fell below Config.fall_com_height in a stance phase",
}


def _context(config: Config, states, schedule, t, params):
    c = config.one("context")
    return c.call("sense", states.get(c.name, ()), Sense(schedule, t, config), params)[1]


def init_carry(schedule: sch.BeltSchedule, config: Config, p_default=None, params=None,
               state=None, t0=0.0) -> Carry:
    """Carry at the start of a run: default controller, each component's initial state."""
    params = Params() if params is None else params
    p0 = jnp.asarray(C.DEFAULT_P if p_default is None else p_default, dtype=jnp.float64)
    s0 = jnp.asarray(C.INITIAL_STATE if state is None else state, dtype=jnp.float64)
    t0 = jnp.asarray(t0, dtype=jnp.float64)
    start = Start(schedule, t0, p0, _context(config, {}, schedule, t0, params), config)
    return Carry(
        i=jnp.asarray(0, jnp.int32), t=t0, s=s0, p_good=p0,
        states={c.name: c.init(params, start) for c in config.components},
        last_J=jnp.asarray(jnp.inf, jnp.float64), prev_t2=jnp.asarray(jnp.nan, jnp.float64),
        fallen=jnp.asarray(False), fall_stride=jnp.asarray(-1, jnp.int32),
        fall_cause=jnp.asarray(0, jnp.int32),
    )


class _Hooks:
    """Calls the components' hooks in one stride: keeps their states and, per component,
    the outputs of each hook called (for its ``record`` hook)."""

    def __init__(self, states: dict, params):
        self.states, self.seen, self.params = dict(states), {}, params

    def __call__(self, c, hook: str, inputs):
        self.states[c.name], out = c.call(hook, self.states[c.name], inputs, self.params)
        self.seen.setdefault(c.name, {})[hook] = out
        return out


def walk_stride(s, p_cmd, t, params: Params, z_velocity, schedule, config: Config, states: dict):
    """The walker's two steps of a stride with command ``p_cmd`` (8,), starting at time ``t``.

    Each step: the sensing component observes, the devices add their
    controller inputs, the controller chooses the controls, the swing foot
    lands, the devices give their stance forces, the plant steps.

    Returns:
      ``(s_next (5,), outs, states, seen)``: ``outs`` a
      :class:`~locad_jax.model.walker.StepOut` of (2,) arrays (odd, even step),
      ``states`` the components' states after the stride, ``seen`` ``{name: {hook:
      outputs}}`` of the per-step hooks (the even step's).
    """
    call = _Hooks(states, params)
    s, outs = _walk(call, s, p_cmd, t, params, z_velocity, schedule, config)
    return s, outs, call.states, call.seen


def _walk(call: _Hooks, s, p_cmd, t, params, z_velocity, schedule, config):
    """:func:`walk_stride` with the hooks called through ``call``: ``(s_next, outs)``."""
    t_stride = t
    gains = params.gains * params.gain_scaling
    zero = jnp.zeros((), dtype=p_cmd.dtype)
    noms = (jnp.concatenate([p_cmd[0:3], jnp.stack([zero, zero])]), p_cmd[3:8])
    sensing, swing = config.one("sensing"), config.one("swing")
    devices = config.slot("device")
    outs = []
    for k, odd in enumerate((True, False)):
        v_stance = sch.speed(schedule, t, 0 if odd else 1)
        obs = call(sensing, "observe", Observe(s, v_stance, z_velocity[k], odd, config))
        extra = [call(d, "feedback", Feedback(t, odd, config))
                 for d in devices if d.has("feedback")]
        u = controller.controls(obs, noms[k], gains, sum(extra[1:], extra[0]) if extra else None,
                                params.vfoot_nominal)
        landing = call(swing, "land", Land(u, t_stride, odd, config))
        u = landing.controls
        forces = tuple(call(d, "stance", Stance(u.theta_end, t, odd, config)) for d in devices)
        s, o = walker.step(s, u, t, odd, walker.Environment(schedule, forces, landing.foot_mass),
                           noms[k][3], config)
        t = o.t_midstance
        outs.append(o)
    return s, jax.tree_util.tree_map(lambda a, b: jnp.stack([a, b]), *outs)


def walk(s, p_try, t, params: Params, z_velocity, schedule, config: Config):
    """One stride's two steps from the components' initial states: ``(s_next (5,), outs)``."""
    fresh = init_carry(schedule, config, params=params)
    s, outs, _, _ = walk_stride(s, p_try, t, params, z_velocity, schedule, config, fresh.states)
    return s, outs


def stance_times(prev_t2, outs):
    """(2,) stance times on belt 1 (the previous stride's last half step ``prev_t2`` and
    this stride's first) and belt 2 (the odd step's second half and the even step's first)."""
    return jnp.stack([prev_t2 + outs.first_half_time[0],
                      outs.second_half_time[0] + outs.first_half_time[1]])


def cost_inputs(outs, sensing, schedule, prev_t2, config) -> Cost:
    """The objective's :class:`~locad_jax.model.hooks.Cost` of a stride (belt 1's stance
    time from this stride's own halves where there is no previous stride, ``prev_t2`` NaN)."""
    stance = stance_times(prev_t2, outs)
    fallback = outs.second_half_time[1] + outs.first_half_time[0]
    return Cost(outs, outs.state_next, sensing, config, schedule,
                jnp.where(jnp.isfinite(stance), stance, fallback))


def _tuned(call: _Hooks, config: Config, step, explore, t):
    """Step 5 for the devices with controls in the learner's (``Config.learner_controls``):
    each takes its part of the learner's step (``step[8:]``) and of ``explore``; returns
    the (k_c,) controls they try."""
    out, at = [], 0
    for d in config.slot("device"):
        if d.learner_controls:
            part = slice(at, at + d.learner_controls)
            out.append(call(d, "tune", Tune(step[N_P:][part], explore[part], t, config)))
            at += d.learner_controls
    return jnp.concatenate(out)


def _learner_state(call: _Hooks, config: Config, s, t):
    """``s`` (5,) with the devices' ``learner_state`` entries at time ``t`` appended."""
    return jnp.concatenate([s] + [call(d, "learner_state", LearnerInput(t, config))
                                  for d in config.slot("device") if d.learner_states])


def sensed_cost(J, z_mult, z_add, params):
    """The cost the learner senses: ``J (1 + s_mult z_mult) + s_add z_add``."""
    return J * (1.0 + params.energy_noise_mult * z_mult) + params.energy_noise_add * z_add


def _freeze(new: Carry, old: Carry, stop, config: Config) -> Carry:
    """``old`` where ``stop`` (() bool), else ``new``; a component's
    ``keeps_when_stopped`` fields are taken from ``new`` (they are ``old``'s already)."""
    out = jax.tree_util.tree_map(lambda n, o: jnp.where(stop, o, n), new, old)
    kept = {c.name: out.states[c.name]._replace(
        **{f: getattr(new.states[c.name], f) for f in c.keeps_when_stopped})
        for c in config.components if c.keeps_when_stopped}
    return out._replace(states={**out.states, **kept}) if kept else out


def stride(carry: Carry, z: Noise, params: Params, schedule: sch.BeltSchedule, p_default,
           config: Config):
    """One stride. Returns ``(next carry, record dict)`` (records NaN once fallen)."""
    i = carry.i
    call = _Hooks(carry.states, params)
    states, seen = call.states, call.seen
    learner, memory = config.one("learner"), config.one("memory")
    # 1-2. Exploration and the learner's gradient step.
    xi = params.exploration * z.explore
    proposal = call(learner, "propose", Propose(config))
    extra = config.learner_controls
    step, grad = ((proposal.step[:N_P], proposal.gradient[:N_P]) if extra
                  else (proposal.step, proposal.gradient))
    # 3-4. Memory use.
    anchor = _context(config, states, schedule, carry.t, params).anchor
    used = call(memory, "recall", Recall(carry.p_good, grad, carry.last_J, p_default,
                                         anchor, config))
    # 5. New controller (and the cues the walker tracks), and the one tried.
    p_good = carry.p_good + used.dm + step
    for c in config.slot("pacing"):
        p_good = p_good + call(c, "command", Pace(carry.t, p_good, config))
    p_try = p_good + xi
    if extra:   # the devices' own tuned controls, explored with the same sigma
        q_try = _tuned(call, config, proposal.step, params.exploration * z.extra, carry.t)
    # 5b. Modules in parallel: the command walked, and what the learner records (p_try
    # unless a module's option says otherwise).
    p_cmd = p_learn = p_try
    for c in config.slot("command"):
        out = call(c, "command", Command(p_cmd, p_try, carry.t, config, p_learn))
        p_cmd, p_learn = out.p_cmd, out.p_learn
    # 6. Walk one stride.
    s_next, outs = _walk(call, carry.s, p_cmd, carry.t, params, z.velocity, schedule, config)
    t_end = outs.t_midstance[1]
    after = AfterStride(outs, carry.t, t_end, config)
    for c in config.slot("command") + config.slot("pacing"):
        if c.has("update"):
            call(c, "update", after)
    # 7. Cost, as sensed.
    sensing = config.one("sensing")
    J_true = call(config.one("objective"), "cost",
                  cost_inputs(outs, states[sensing.name], schedule, carry.prev_t2, config))
    J = sensed_cost(J_true, z.energy_mult, z.energy_add, params)
    fell = outs.fallen[0] | outs.fallen[1] | ~jnp.all(jnp.isfinite(s_next)) | ~jnp.isfinite(J)
    low = jnp.asarray(False)
    if config.fall_com_height is not None:   # the lowest height of the stance phases
        low = walker.lowest_height(outs.theta_end) < config.fall_com_height
        fell = fell | low
    stop = carry.fallen | fell
    # 8-11. The learner records the stride and refits (a fallen walker's window is kept).
    x, x_next = carry.s, s_next
    if config.learner_states:
        x = _learner_state(call, config, carry.s, carry.t)
        x_next = _learner_state(call, config, s_next, t_end)
    if extra:
        p_learn = jnp.concatenate([p_learn, q_try])
    call(learner, "update", Learn(i, x, p_learn, x_next, J, stop, config))
    # 12-13. Memory formation, and the next context, sensed at the stride's end.
    call(memory, "update", Remember(i, p_good, J, used, p_default,
                                    _context(config, states, schedule, t_end, params).value,
                                    z.context, anchor, config))

    new = Carry(i=i + 1, t=t_end, s=s_next, p_good=p_good, states=states, last_J=J,
                prev_t2=outs.second_half_time[1], fallen=carry.fallen,
                fall_stride=carry.fall_stride, fall_cause=carry.fall_cause)
    new = _freeze(new, carry, stop, config)
    cause = jnp.select([outs.fallen[0], outs.fallen[1], ~jnp.all(jnp.isfinite(s_next)), low],
                       [1, 2, 3, 5], 4).astype(jnp.int32)
    first = ~carry.fallen & fell
    new = new._replace(i=i + 1, fallen=stop,
                       fall_stride=jnp.where(first, i, carry.fall_stride),
                       fall_cause=jnp.where(first, cause, carry.fall_cause))

    stance = stance_times(carry.prev_t2, outs)
    rec = dict(
        t_start=carry.t, t_end=t_end, state=carry.s, p_good=p_good, p_try=p_try, J=J,
        f_energy=walker.energy_rate(outs.energy, outs.step_time),
        v_belt=sch.speeds(schedule, carry.t), theta_end=outs.theta_end, push_off=outs.push_off,
        step_time=outs.step_time, first_half_time=outs.first_half_time, stance_time=stance,
        step_energy=outs.energy, work_pushoff=outs.work_pushoff,
        work_heelstrike=outs.work_heelstrike,
    )
    rinputs = lambda c: RecordInputs(carry.states[c.name], outs, carry.t, t_end,  # noqa: E731
                                     seen.get(c.name, {}), config)
    for c in config.components:
        if c.has("record"):
            rec.update(c.call("record", states[c.name], rinputs(c), params)[1])
    declared = rec_mod.declared()
    out = {}
    for name in config.record:
        if name == "fallen":
            out[name] = stop
            continue
        value = rec.get(name)
        if value is None:   # a record of a component that is not selected
            r = declared[name]
            value = jnp.full(r.shape, r.fill, jnp.float64)
        out[name] = jnp.where(stop, jnp.nan, value)
    return new, out
