"""Gait analysis: the stride map, its periodic gait, Floquet multipliers, the internal model.

Everything is in the model's non-dimensional units (lengths in leg lengths,
time in sqrt(L/g), speeds in sqrt(g L); :func:`locad_jax.model.constants.speed_unit`
converts m/s, and :mod:`locad_jax.workflows.protocols` does it for protocols). Belt
speeds are negative (the belts move backwards), belt 1 first, e.g. the
classic split belt's adaptation is ``(-0.5, -0.25)``.

* :func:`stride_map`: mid-stance state (5,) and controller (8,) to the
  mid-stance state after one stride (two steps), without noise, from fresh
  sensing, device and swing states (:func:`locad_jax.model.stride.walk_stride`).
* :func:`periodic_gait`: its fixed point. Mid-stance is defined by
  ``theta = 0`` (the walker's event), so the map's first entry is 0 whatever
  the input; the unknowns are the other four entries, the learner's
  ``x = s[1:] = (omega, y, S, v_sw)``. A split-belt gait is period-2 in steps
  but period-1 in strides, so one stride is the period. Solved by a fixed
  number of Newton iterations (``lax.fori_loop``: jit/vmap friendly) with a
  :func:`jax.custom_jvp` whose derivative is the implicit function
  theorem's ``dx*/dq = (I - M_x)^-1 M_q`` (no differentiation through the
  iterations; forward mode tested, reverse mode by transposition, untested).
* :func:`floquet_multipliers`: eigenvalues of ``M_x = dx'/dx`` at the fixed
  point; :func:`gain_scaling_curve` their largest modulus against
  ``Params.gain_scaling`` (the paper's Fig. 3 stability curve).
* :func:`internal_model_at_gait`: the learner's least-squares internal model
  ``x' = A x + B p + c`` (:func:`locad_jax.model.components.learner.least_squares`) fitted on a
  window of strides walked at the gait with exploration (learning and memory
  off), next to the true Jacobians ``M_x`` (4, 4) and ``M_p`` (4, 8).
* :func:`steady_state_cost` / :func:`true_gradient`: the objective of a
  stride walked at the periodic gait and its exact gradient in ``p`` (the
  quantity the learner's eq. 7 estimates, :func:`locad_jax.model.components.learner.asymptotic_gradient`).
* :func:`gait_linearization`: the gait and the stride's Jacobians there from
  one forward-mode pass; all of the above (but :func:`periodic_gait`'s
  derivatives) reuse its single compiled Newton loop in eager calls.

* :func:`tied_kinematics`: the default controller's steady tied-belt
  kinematics, the memory of the task-error objective
  (:data:`locad_jax.model.components.task_error.TIED_KINEMATICS`).

``config`` may be unresolved; it is resolved here (select a device in it to
differentiate with respect to its parameters).
"""

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..model import constants as C
from ..model import schedule as sch
from ..model import stride as strides
from ..model.components import learner, task_error
from ..model.config import Config, is_concrete, resolve
from ..model.params import Params, as_arrays
from ..numerics import compiler
from . import loop

#: Default Newton iterations of :func:`periodic_gait` (quadratic convergence: 4 reach 1e-13 from
#: the release's initial state).
NEWTON_ITERS = 6
#: Default continuation iterations of :func:`periodic_gait` from its default initial guess.
CONTINUATION = 8
#: Levenberg-Marquardt damping of the Newton steps (far below sigma_min(I - M_x)^2 ~ 0.05).
DAMPING = 1e-12
#: |residual| (max over the 4 entries) under which a gait counts as converged.
TOLERANCE = 1e-9


_CONSTANT_TIMES = np.asarray([0.0, sch.PAD_TIME])


def constant_schedule(v_belts) -> sch.BeltSchedule:
    """Belt speeds (2,) held constant: a two-knot :class:`BeltSchedule` (differentiable)."""
    v = jnp.asarray(v_belts, dtype=jnp.float64)
    if v.shape != (2,):
        raise ValueError(f"v_belts: expected shape (2,) (belt 1, belt 2), got {v.shape}")
    return sch.BeltSchedule(t=jnp.asarray(_CONSTANT_TIMES), v=jnp.stack([v, v]))


def _schedule(v_belts, schedule):
    if (v_belts is None) == (schedule is None):
        raise ValueError("v_belts / schedule: give exactly one (constant belt speeds (2,) or a "
                         "BeltSchedule)")
    return constant_schedule(v_belts) if schedule is None else schedule


def _resolve(config: Config, schedule, params) -> Config:
    """``config`` as it is when resolved, else resolved for ``schedule`` and ``params``. The
    gait functions build constant schedules whose knot times are fixed
    (:func:`constant_schedule`), so one built under a transform (times traced) resolves by
    those times."""
    if config.segments is not None:
        return config
    times = schedule.t
    if not is_concrete(times) and times.shape == _CONSTANT_TIMES.shape:
        schedule = sch.BeltSchedule(t=_CONSTANT_TIMES, v=np.zeros(_CONSTANT_TIMES.shape + (2,)))
    return resolve(config, schedule, params)


def stride_map(state, p, v_belts=None, params: Params = Params(), config: Config = Config(),
               t=0.0, schedule: sch.BeltSchedule | None = None):
    """The next mid-stance state after one noiseless stride (two steps).

    Args:
      state: (5,) mid-stance state (theta, omega, y, S, v_sw); theta is ~0 at mid-stance.
      p: (8,) controller (:data:`locad_jax.model.constants.DEFAULT_P`'s layout).
      v_belts: (2,) constant belt speeds (non-dimensional, sqrt(g L); negative), or None
        with ``schedule``.
      params: parameters (devices, gains, ``gain_scaling``, body); noise parameters unused.
      config: static configuration (devices, numerics); resolved here if it is not.
      t: () start time of the stride (sqrt(L/g); matters for schedules and timed devices).
      schedule: a :class:`BeltSchedule` instead of ``v_belts``.

    Returns:
      (5,) mid-stance state after the stride (its theta is exactly 0).
      Differentiable (``jax.jacfwd``) in ``state``, ``p``, ``v_belts`` and ``params``.
    """
    return stride_outputs(state, p, v_belts, params, config, t, schedule)[0]


def stride_outputs(state, p, v_belts=None, params: Params = Params(), config: Config = Config(),
                   t=0.0, schedule: sch.BeltSchedule | None = None):
    """:func:`stride_map` and the stride's per-step :class:`~locad_jax.model.walker.StepOut` (2,)."""
    schedule = _schedule(v_belts, schedule)
    config = _resolve(config, schedule, params)
    return _walk_jit(jnp.asarray(state, jnp.float64), jnp.asarray(p, jnp.float64),
                     jnp.asarray(t, jnp.float64), as_arrays(params), jnp.zeros(2), schedule,
                     config)


_walk_jit = compiler.jit(strides.walk, static_argnames=("config",))


def _x_map(x, p, schedule, params, config, t):
    """The map on the learner's x = s[1:] (4,) (mid-stance theta = 0) and the stride's cost
    (the objective component's, its state and the sensing state from their starts)."""
    s = jnp.concatenate([jnp.zeros(1, x.dtype), x])
    fresh = strides.init_carry(schedule, config, params=params)
    s_next, outs, states, _ = strides.walk_stride(s, p, t, params, jnp.zeros(2), schedule,
                                                  config, fresh.states)
    obj = config.one("objective")
    _, J = obj.call("cost", states.get(obj.name, ()),
                    strides.cost_inputs(outs, states[config.sensing], schedule, fresh.prev_t2,
                                        config), params)
    return s_next[1:], J


class Linearization(NamedTuple):
    """The stride map and its cost at a state, with their Jacobians on (x (4,), p (8,)).

    Attributes:
      x_next: (4,) next x; J: () cost of the stride (``Config.objective``, noiseless).
      Mx: (4, 4) dx'/dx; Mp: (4, 8) dx'/dp; Jx: (4,) dJ/dx; Jp: (8,) dJ/dp.
    """

    x_next: jnp.ndarray
    J: jnp.ndarray
    Mx: jnp.ndarray
    Mp: jnp.ndarray
    Jx: jnp.ndarray
    Jp: jnp.ndarray


def _linearize(x, p, schedule, params, config, t) -> Linearization:
    """One forward-mode pass (12 tangents) through the stride: values and Jacobians."""
    def f(z):
        xn, J = _x_map(z[:4], z[4:], schedule, params, config, t)
        out = jnp.concatenate([xn, J[None]])
        return out, out
    jac, val = jax.jacfwd(f, has_aux=True)(jnp.concatenate([x, p]))
    return Linearization(val[:4], val[4], jac[:4, :4], jac[:4, 4:], jac[4, :4], jac[4, 4:])


def _newton(x0, p, schedule, params, config, t, iterations, continuation, p0, v0):
    """Newton on ``x - M(x) = 0`` with ``continuation`` steps from ``(p0, v0)`` to ``(p, belts)``.

    ``continuation + iterations`` updates, then a last evaluation at the
    final iterate: one traced stride (:func:`_linearize`) for everything.
    Returns ``(x (4,), residual (), Linearization at x)``.
    """
    n = continuation + iterations
    v0 = jnp.broadcast_to(v0, schedule.v.shape)
    dv = schedule.v - v0

    def body(k, carry):
        x, _, _ = carry
        lam = jnp.minimum(1.0, (k + 1.0) / (continuation + 1.0))
        sched = sch.BeltSchedule(schedule.t, v0 + lam * dv)
        lin = _linearize(x, p0 + lam * (p - p0), sched, params, config, t)
        r = lin.x_next - x
        # Levenberg-Marquardt with a tiny damping: Newton's step where I - M_x is regular, a
        # bounded one along a neutral direction (gain_scaling 0: S does not feed back, and its
        # gaits form a line of fixed points).
        D = lin.Mx - jnp.eye(4)
        step = jnp.linalg.solve(D.T @ D + DAMPING * jnp.eye(4), D.T @ r)
        x_new = jnp.where(k < n, x - step, x)
        return x_new, jnp.max(jnp.abs(r)), lin

    lin0 = jax.eval_shape(lambda: _linearize(x0, p, schedule, params, config, t))
    lin0 = jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), lin0)
    x, res, lin = jax.lax.fori_loop(0, n + 1, body, (x0, jnp.asarray(jnp.inf), lin0))
    return x, res, lin


# Jitted once per (config, iterations, continuation) and input shapes: every public function
# below calls it, so that eager calls share one compiled Newton loop (110-230 s to compile on
# the shared 2-core machine at load ~15).
_newton_jit = compiler.jit(_newton, static_argnames=("config", "iterations", "continuation"))


class Gait(NamedTuple):
    """A periodic gait (fixed point of the stride map).

    Attributes:
      state: (5,) mid-stance state (theta = 0, omega, y, S, v_sw) repeated every stride.
      residual: () max |x' - x| over the 4 free entries at ``state``.
      converged: () bool, ``residual < TOLERANCE`` (False for NaN: a fall).
    """

    state: jnp.ndarray
    residual: jnp.ndarray
    converged: jnp.ndarray


def _prepare(p, v_belts, params, config, t, schedule, initial, iterations, continuation):
    if not isinstance(iterations, int) or iterations < 1:
        raise ValueError(f"iterations={iterations!r}: must be an integer >= 1")
    if not isinstance(continuation, int) or continuation < 0:
        raise ValueError(f"continuation={continuation!r}: must be an integer >= 0")
    schedule = _schedule(v_belts, schedule)
    config = _resolve(config, schedule, params)
    x0 = jnp.asarray(C.INITIAL_STATE if initial is None else initial, jnp.float64)
    if x0.shape not in ((4,), (5,)):
        raise ValueError(f"initial: expected shape (5,) or (4,), got {x0.shape}")
    p = jnp.asarray(p, jnp.float64)
    if p.shape != (8,):
        raise ValueError(f"p: expected shape (8,), got {p.shape}")
    if initial is None:     # continuation from the release's gait of its default controller
        p0, v0 = jnp.asarray(C.DEFAULT_P), jnp.asarray(C.CONTEXT_ANCHOR)
    else:                   # from a given guess: the same loop, continuation steps at the target
        p0, v0 = p, schedule.v
    return (x0[-4:], p, schedule, as_arrays(params), config, jnp.asarray(t, jnp.float64),
            continuation, p0, v0)


def gait_linearization(p, v_belts=None, params: Params = Params(), config: Config = Config(), *,
                       t=0.0, schedule: sch.BeltSchedule | None = None, initial=None,
                       iterations: int = NEWTON_ITERS, continuation: int = CONTINUATION):
    """The periodic gait and the stride's :class:`Linearization` there (one traced stride).

    The cheapest way to everything at a gait (Floquet multipliers, the true
    Jacobians, the steady-state gradient :func:`true_gradient`); not itself
    differentiated (use :func:`periodic_gait` for derivatives of the gait).
    Arguments as :func:`periodic_gait`. Returns ``(Gait, Linearization)``.
    """
    x0, p, schedule, params, config, t, cont, p0, v0 = _prepare(
        p, v_belts, params, config, t, schedule, initial, iterations, continuation)
    x, res, lin = _newton_jit(x0, p, schedule, params, config, t, iterations, cont, p0, v0)
    state = jnp.concatenate([jnp.zeros(1, x.dtype), x])
    return Gait(state, res, res < TOLERANCE), lin


def periodic_gait(p, v_belts=None, params: Params = Params(), config: Config = Config(), *,
                  t=0.0, schedule: sch.BeltSchedule | None = None, initial=None,
                  iterations: int = NEWTON_ITERS, continuation: int = CONTINUATION) -> Gait:
    """The period-1 (in strides) gait of controller ``p`` at constant belt speeds.

    Newton's method on ``x - M(x) = 0`` over the free entries ``x = s[1:]``
    (theta is fixed at 0 by the mid-stance event). From the default
    ``initial`` (the release's gait of the default controller at the anchor
    speeds (-0.35, -0.35)), the first ``continuation`` iterations move the
    controller and belt speeds linearly from there to ``(p, v_belts)``
    (the gait of a split belt is far from the tied one: S ~ -14), then
    ``iterations`` plain Newton iterations follow; all in one ``lax.fori_loop``.
    Its derivatives in ``p``, ``v_belts`` and ``params`` follow the implicit
    function theorem (a :func:`jax.custom_jvp`: ``dx* = (I - M_x)^-1 dM`` with
    ``M_x`` from the loop's last evaluation and ``dM`` one jitted stride's jvp);
    the iterations are not differentiated. Its primal is the compiled loop of
    :func:`gait_linearization`.

    Args:
      p: (8,) controller; v_belts: (2,) belt speeds (non-dimensional), or ``schedule``
        (constant over the stride for a fixed point to exist).
      params: as in :func:`stride_map`.
      config: as in :func:`stride_map`.
      t: as in :func:`stride_map`.
      initial: (5,) or (4,) initial guess (e.g. the walker's current mid-stance state).
      iterations: static number of Newton iterations at the target (>= 1).
      continuation: static number of continuation iterations (>= 0). From a given
        ``initial`` they are plain Newton iterations at the target (one compiled loop serves
        both cases).

    Returns:
      :class:`Gait`.
    """
    x0, p, schedule, params, config, t, cont, p0, v0 = _prepare(
        p, v_belts, params, config, t, schedule, initial, iterations, continuation)
    x, res = _gait_x(config, iterations, cont, x0, p, schedule, params, t, p0, v0)
    return Gait(jnp.concatenate([jnp.zeros(1, x.dtype), x]), res, res < TOLERANCE)


_x_map_jit = compiler.jit(_x_map, static_argnames=("config",))


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1, 2))
def _gait_x(config, iterations, cont, x0, p, schedule, params, t, p0, v0):
    """The gait's x (4,) and residual: the compiled Newton loop, differentiated implicitly."""
    x, res, _ = _newton_jit(x0, p, schedule, params, config, t, iterations, cont, p0, v0)
    return x, res


@_gait_x.defjvp
def _gait_x_jvp(config, iterations, cont, primals, tangents):
    """Implicit function theorem: ``dx* = (I - M_x)^-1 (dM/dq dq)`` at the gait, for every
    input q but the guesses (one jitted stride's jvp; linear in the tangents, so reverse
    mode transposes it)."""
    x0, p, schedule, params, t, p0, v0 = primals
    _, dp, dschedule, dparams, dt, _, _ = tangents
    x, res, lin = _newton_jit(x0, p, schedule, params, config, t, iterations, cont, p0, v0)
    _, dM = jax.jvp(lambda q, sc, pr, tt: _x_map_jit(x, q, sc, pr, config, tt)[0],
                    (p, schedule, params, t), (dp, dschedule, dparams, dt))
    dx = jnp.linalg.solve(jnp.eye(4) - lin.Mx, dM)
    return (x, res), (dx, jnp.zeros_like(res))


def jacobians(state, p, v_belts=None, params: Params = Params(), config: Config = Config(), *,
              t=0.0, schedule: sch.BeltSchedule | None = None):
    """True Jacobians of the stride map on x = s[1:] at ``state``: ``(M_x (4, 4), M_p (4, 8))``."""
    schedule = _schedule(v_belts, schedule)
    config = _resolve(config, schedule, params)
    lin = _linearize(jnp.asarray(state, jnp.float64)[-4:], jnp.asarray(p, jnp.float64), schedule,
                     params, config, jnp.asarray(t, jnp.float64))
    return lin.Mx, lin.Mp


def floquet_multipliers(p, v_belts=None, params: Params = Params(), config: Config = Config(),
                        **kw):
    """Eigenvalues (4,) complex of ``M_x = dx'/dx`` at the periodic gait, largest modulus first.

    ``|.| < 1`` everywhere: the gait is asymptotically stable stride to stride.
    Keywords as :func:`periodic_gait` (``t``, ``schedule``, ``initial``, ``iterations``,
    ``continuation``). NaN where no gait was found (check :func:`periodic_gait`).
    """
    gait, lin = gait_linearization(p, v_belts, params, config, **kw)
    ev = jnp.linalg.eigvals(lin.Mx)
    ev = jnp.where(gait.converged, ev, jnp.nan)
    return ev[jnp.argsort(-jnp.abs(ev))]


def gain_scaling_curve(scales, p=C.DEFAULT_P, v_belts=(-0.35, -0.35), params: Params = Params(),
                       config: Config = Config(), **kw):
    """Largest Floquet multiplier modulus per feedback-gain scaling (vmapped).

    Args:
      scales: (n,) values of ``Params.gain_scaling`` (0: no feedback), >= 0.
      p: as in :func:`floquet_multipliers`.
      v_belts: as in :func:`floquet_multipliers`.
      params: as in :func:`floquet_multipliers`.
      config: as in :func:`floquet_multipliers`.

    Returns:
      (n,) ``max |multiplier|`` (>= 1: not asymptotically stable; NaN: no gait found).
      At ``gain_scaling = 0`` the integral S does not feed back: the gaits form a line and
      the largest multiplier is 1 (neutral), which the damped Newton step handles.
    """
    scales = jnp.asarray(scales, jnp.float64)
    if scales.ndim != 1:
        raise ValueError(f"scales: expected a 1-d array, got shape {scales.shape}")
    if is_concrete(scales) and bool(jnp.any(scales < 0)):
        raise ValueError("scales: gain_scaling must be >= 0")
    config = _resolve(config, _schedule(v_belts, kw.get("schedule")) if v_belts is not None
                      else kw["schedule"], params)

    def one(g):
        return jnp.max(jnp.abs(floquet_multipliers(p, v_belts, params._replace(gain_scaling=g),
                                                   config, **kw)))
    if not is_concrete(scales):        # under a transform: vmapped
        return jax.vmap(one)(scales)
    # Concrete scales: one compiled Newton loop reused per scale (vmapping it compiles a
    # batched copy, several times slower to build on CPU than the whole curve takes to run).
    return jnp.stack([one(g) for g in scales])


def steady_state_cost(p, v_belts=None, params: Params = Params(), config: Config = Config(), **kw):
    """Objective (``Config.objective``, noiseless) of the stride at ``p``'s periodic gait: ().

    Differentiable in ``p``, ``v_belts`` and ``params`` through :func:`periodic_gait`
    (implicit function theorem). Keywords as :func:`periodic_gait`.
    """
    schedule = _schedule(v_belts, kw.pop("schedule", None))
    config = _resolve(config, schedule, params)
    gait = periodic_gait(p, None, params, config, schedule=schedule, **kw)
    _, J = _x_map(gait.state[1:], jnp.asarray(p, jnp.float64), schedule, params, config,
                  jnp.asarray(kw.get("t", 0.0), jnp.float64))
    return J


class TrueGradient(NamedTuple):
    """Exact gradients of the objective in the controller at a periodic gait.

    Attributes:
      steady_state: (8,) ``dJ(x*(p), p)/dp = Jx (I - Mx)^-1 Mp + Jp``: the quantity eq. 7
        estimates (:func:`locad_jax.model.components.learner.asymptotic_gradient`).
      one_stride: (8,) ``Jp``, the state held at the gait (the learner's ``G``).
      J: () the objective at the gait; gait: the :class:`Gait`.
    """

    steady_state: jnp.ndarray
    one_stride: jnp.ndarray
    J: jnp.ndarray
    gait: Gait


def true_gradient(p, v_belts=None, params: Params = Params(), config: Config = Config(),
                  **kw) -> TrueGradient:
    """The exact steady-state and one-stride gradients (8,) of the objective in ``p``.

    Eq. 7 with the true Jacobians (one forward-mode pass through the stride at
    the gait, :func:`gait_linearization`), equal to ``jax.grad`` of
    :func:`steady_state_cost` (tested) at a fraction of its compile time.
    Keywords as :func:`periodic_gait`.
    """
    gait, lin = gait_linearization(p, v_belts, params, config, **kw)
    g = learner.asymptotic_gradient(lin.Mx, lin.Mp, lin.Jx, lin.Jp, True)
    nan = jnp.where(gait.converged, 0.0, jnp.nan)
    return TrueGradient(g + nan, lin.Jp + nan, lin.J + nan, gait)


class InternalModel(NamedTuple):
    """The learner's fitted internal model next to the true Jacobians at a gait.

    Attributes:
      A: (4, 4) fitted dx'/dx; B: (4, 8) fitted dx'/dp (learner's least squares).
      F: (4,) fitted dJ/dx; G: (8,) fitted dJ/dp (performance model).
      Mx: (4, 4), Mp: (4, 8) true Jacobians (autodiff) at the gait.
      gait: the :class:`Gait` walked.
      gradient: (8,) the learner's eq. 7 gradient from (A, B, F, G).
    """

    A: jnp.ndarray
    B: jnp.ndarray
    F: jnp.ndarray
    G: jnp.ndarray
    Mx: jnp.ndarray
    Mp: jnp.ndarray
    gait: Gait
    gradient: jnp.ndarray


def internal_model_at_gait(key, p=C.DEFAULT_P, v_belts=(-0.35, -0.35), params: Params = Params(),
                           config: Config = Config(), *, strides_fit: int | None = None,
                           ) -> InternalModel:
    """Fit the learner's internal model on strides walked at the periodic gait of ``p``.

    The walker starts at the gait and walks ``strides_fit`` strides (default:
    the learner's window, ``config.window``) with exploration
    ``params.exploration`` and the sensory noise of ``params``, learning and
    memory off (``learning_rate = memory_rate = memory_formation_rate = 0``),
    through the full stride (:func:`locad_jax.model.stride.stride`); the window is
    fitted with :func:`locad_jax.model.components.learner.least_squares` exactly as the learner
    does (eq. 5-6) and compared with the true Jacobians at the gait.

    Args:
      key: JAX key of the exploration and noise draws.
      strides_fit: static number of strides fitted (>= 14).
    """
    n = config.window if strides_fit is None else strides_fit
    if not isinstance(n, int) or n < 14:
        raise ValueError(f"strides_fit={n!r}: must be an integer >= 14 (13 unknowns)")
    schedule = constant_schedule(v_belts)
    p = jnp.asarray(p, jnp.float64)
    config = _resolve(config, schedule, params)
    quiet = as_arrays(params._replace(learning_rate=0.0, memory_rate=0.0,
                                      memory_formation_rate=0.0))
    gait, lin = gait_linearization(p, None, params, config, schedule=schedule)
    carry = strides.init_carry(schedule, config, p_default=p, params=quiet, state=gait.state)
    res = loop.run(key, quiet, schedule, p, carry, None,
                   config.replace(n_strides=n, record=("state", "p_try", "J"), record_every=1))
    s, ptry, J = res.records["state"], res.records["p_try"], res.records["J"]
    s_next = jnp.concatenate([s[1:], res.carry.s[None]])
    Z = jnp.concatenate([s[:, 1:], ptry], axis=1)
    Y = jnp.concatenate([s_next[:, 1:], J[:, None]], axis=1)
    beta, _, _ = learner.least_squares(Z, Y)
    A, B = beta[:4, :4].T, beta[4:, :4].T
    F, G = beta[:4, 4], beta[4:, 4]
    grad = learner.asymptotic_gradient(A, B, F, G, True)
    return InternalModel(A, B, F, G, lin.Mx, lin.Mp, gait, grad)


def _tied_steady(speeds, n_strides, measure):
    """``measure(outs, v)`` of the last of ``n_strides`` strides of the default controller
    walking on tied belts at each speed ``v`` (no learning, no exploration, no noise)."""
    params = as_arrays(Params())
    p = jnp.asarray(C.DEFAULT_P, jnp.float64)
    v = jnp.asarray(speeds, jnp.float64)
    schedules = sch.BeltSchedule(jnp.stack([jnp.zeros_like(v), jnp.full_like(v, sch.PAD_TIME)], 1),
                                 jnp.stack([jnp.stack([-v, -v], 1)] * 2, 1))
    one = sch.BeltSchedule(schedules.t[0], schedules.v[0])
    cfg = resolve(Config(n_strides=1), one, params)

    def steady(schedule, speed):
        c0 = strides.init_carry(schedule, cfg, params=params)

        def body(c, _):
            s, t, states = c
            s, outs, states, _ = strides.walk_stride(s, p, t, params, jnp.zeros(2), schedule,
                                                     cfg, states)
            return (s, outs.t_midstance[1], states), measure(outs, speed)

        _, f = jax.lax.scan(body, (c0.s, c0.t, c0.states), None, length=n_strides)
        return f[-1]

    return np.asarray(compiler.jit(jax.vmap(steady))(schedules, v))


def tied_kinematics(speeds=task_error.TIED_SPEEDS, n_strides: int = 150):
    """(len(speeds), 3) steady tied-belt kinematics of the default controller.

    Walks ``n_strides`` strides at each speed (belts at ``-v``) from the
    release's initial state with the default controller ``p`` (no learning,
    no exploration, no noise) and returns the last stride's kinematics
    averaged over its two steps.
    """
    return _tied_steady(speeds, n_strides,
                        lambda outs, v: task_error.features(outs, outs.state_next).mean(axis=0))


def tied_states(speeds=task_error.TIED_SPEEDS, n_strides: int = 400):
    """(len(speeds), 2, 4) steady tied-belt mid-stance states of the default controller
    (:data:`~locad_jax.model.components.task_error.STATE_FEATURES`) that its odd and even
    steps reach, walked as :func:`tied_kinematics`."""
    return _tied_steady(speeds, n_strides, lambda outs, v: task_error.state_features(
        outs.state_next, jnp.stack([-v, -v])))
