"""One stride of the learner and walker (MODEL.md "Learner and memory").

A pure single-participant function ``stride(carry, noise, ...)`` in exactly
the release's order of operations; :mod:`locad_jax.simulate` scans it.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import constants as C
from . import learner, memory, objective, schedule as sch, walker
from .noise import Noise
from .params import Config, Params


class Carry(NamedTuple):
    """State carried between strides (one participant).

    Attributes:
      i: () int, 0-based index of the next stride.
      t: () time at the start of the next stride.
      s: (5,) mid-stance state (theta, omega, y, S, v_sw).
      p_good: (8,) current controller.
      g: (8,) gradient estimate.
      M: (8, 2) memory slope; e: (2,) memory cost slope.
      c: (2,) context (sensed belt speeds) for the next stride.
      last_J: () sensed cost of the last stride (inf before the first).
      hist: (W, 17) ring buffer of the last W strides' records
        ``[x_i (4), p_try (8), x_{i+1} (4), J]`` (x: s without theta); stride
        i is in row ``i % W``.
      prev_t2: () second-half time of the last step (stance time; NaN at start).
      fallen: () bool; fall_stride: () int, 0-based stride of the fall or -1.
    """

    i: jnp.ndarray
    t: jnp.ndarray
    s: jnp.ndarray
    p_good: jnp.ndarray
    g: jnp.ndarray
    M: jnp.ndarray
    e: jnp.ndarray
    c: jnp.ndarray
    last_J: jnp.ndarray
    hist: jnp.ndarray
    prev_t2: jnp.ndarray
    fallen: jnp.ndarray
    fall_stride: jnp.ndarray


def init_carry(schedule: sch.BeltSchedule, config: Config, p_default=None,
               state=None, t0=0.0) -> Carry:
    """Carry at the start of a run: default controller, empty memory and history."""
    p0 = jnp.asarray(C.DEFAULT_P if p_default is None else p_default, dtype=jnp.float64)
    s0 = jnp.asarray(C.INITIAL_STATE if state is None else state, dtype=jnp.float64)
    t0 = jnp.asarray(t0, dtype=jnp.float64)
    W = config.window
    def z(shape):
        return jnp.zeros(shape, jnp.float64)

    return Carry(
        i=jnp.asarray(0, jnp.int32), t=t0, s=s0, p_good=p0, g=z(8), M=z((8, 2)), e=z(2),
        c=sch.speeds(schedule, t0), last_J=jnp.asarray(jnp.inf, jnp.float64),
        hist=z((W, 17)),
        prev_t2=jnp.asarray(jnp.nan, jnp.float64), fallen=jnp.asarray(False),
        fall_stride=jnp.asarray(-1, jnp.int32),
    )


def walk(s, p_try, t, params: Params, noise_v, schedule, config: Config):
    """The walker's two steps of a stride with controller ``p_try`` (8,)."""
    gains = jnp.asarray(C.GAINS) * params.gain_scaling
    zero = jnp.zeros((), dtype=p_try.dtype)
    nom1 = jnp.concatenate([p_try[0:3], jnp.stack([zero, zero])])
    nom2 = p_try[3:8]
    opts = config.step_options
    s1, o1 = walker.step(s, nom1, t, True, gains, params.velocity_noise * noise_v[0],
                         schedule, params.exo, opts)
    s2, o2 = walker.step(s1, nom2, o1.t_midstance, False, gains,
                         params.velocity_noise * noise_v[1], schedule, params.exo, opts)
    outs = jax.tree_util.tree_map(lambda a, b: jnp.stack([a, b]), o1, o2)
    return s2, outs


def stride(carry: Carry, z: Noise, params: Params, schedule: sch.BeltSchedule, p_default,
           config: Config):
    """One stride. Returns ``(next carry, record dict)`` (records NaN once fallen)."""
    W = config.window
    i = carry.i
    # 1-2. Exploration and gradient step with trust region.
    xi = params.exploration * z.explore
    radius = params.trust_region * params.exploration * np.sqrt(8.0)
    dg = learner.gradient_step(carry.g, params.learning_rate, radius)
    # 3-4. Memory use.
    mu = memory.use(carry.M, carry.e, carry.c, carry.p_good, carry.g, p_default,
                    params.nominal_energy, params.memory_rate, params.cosine_power,
                    carry.last_J if config.energy_gate else None)
    # 5. New controller and the one tried.
    p_good = carry.p_good + mu.dm + dg
    p_try = p_good + xi
    # 6. Walk one stride.
    s_next, outs = walk(carry.s, p_try, carry.t, params, z.velocity, schedule, config)
    J_true, f_energy = objective.stride_cost(outs.energy, outs.step_time, outs.theta_end,
                                             params.lambda_energy)
    # 7. Sensed cost.
    J = J_true * (1.0 + params.energy_noise_mult * z.energy_mult) + params.energy_noise_add * z.energy_add
    fell = outs.fallen[0] | outs.fallen[1] | ~jnp.all(jnp.isfinite(s_next)) | ~jnp.isfinite(J)
    stop = carry.fallen | fell
    # 8. Record in the rolling window (ring buffer; a fallen walker's row is kept).
    pos = i % W
    row = jnp.concatenate([carry.s[1:], p_try, s_next[1:], J[None]])
    row = jnp.where(stop, carry.hist[pos], row)
    hist = jax.lax.dynamic_update_index_in_dim(carry.hist, row, pos, 0)
    # 9-11. Internal models and gradient, once the window is full.
    full = i + 1 > W
    g_fit, resid = learner.fit_and_gradient(hist[:, 0:4], hist[:, 4:12], hist[:, 12:16],
                                            hist[:, 16], config.internal_model, full, pos)
    if config.prediction_error_gate:
        g_fit = jnp.where(jnp.abs(resid) > params.prediction_error_threshold, 0.0, g_fit)
    g = jnp.where(full, g_fit, carry.g)
    # 12. Memory formation.
    form = (i >= 1) & ((J < mu.J_mem) | (mu.cos_defined & (mu.cos < 0)))
    dM, de = memory.loss_gradients(carry.M, carry.e, carry.c, p_good, J, p_default,
                                   params.nominal_energy, config.memory_derivative == "exact")
    rate_f = jnp.where(form, params.memory_formation_rate, 0.0)
    M = carry.M - rate_f * dM
    e = carry.e - rate_f * de
    # 13. Next context, sensed at the stride's end.
    t_end = outs.t_midstance[1]
    c = sch.speeds(schedule, t_end) * (1.0 + params.energy_noise_mult * z.context)

    new = Carry(
        i=i + 1, t=t_end, s=s_next, p_good=p_good, g=g, M=M, e=e, c=c, last_J=J,
        hist=carry.hist, prev_t2=outs.second_half_time[1], fallen=carry.fallen,
        fall_stride=carry.fall_stride,
    )
    new = jax.tree_util.tree_map(lambda n, o: jnp.where(stop, o, n), new, carry)
    new = new._replace(i=i + 1, hist=hist, fallen=stop,
                       fall_stride=jnp.where(~carry.fallen & fell, i, carry.fall_stride))

    stance = jnp.stack([carry.prev_t2 + outs.first_half_time[0],
                        outs.second_half_time[0] + outs.first_half_time[1]])
    rec = dict(
        t_start=carry.t, t_end=t_end, context=carry.c, state=carry.s, p_good=p_good,
        p_try=p_try, J=J, f_energy=f_energy, grad=g, memory_M=M, memory_e=e,
        memory_cos=jnp.where(mu.cos_defined, mu.cos, jnp.nan),
        v_belt=sch.speeds(schedule, carry.t), theta_end=outs.theta_end, push_off=outs.push_off,
        step_time=outs.step_time, first_half_time=outs.first_half_time, stance_time=stance,
        step_energy=outs.energy, work_pushoff=outs.work_pushoff,
        work_heelstrike=outs.work_heelstrike,
    )
    rec = {k: jnp.where(stop, jnp.nan, v) for k, v in rec.items() if k in config.record}
    if "fallen" in config.record:
        rec["fallen"] = stop
    return new, rec
