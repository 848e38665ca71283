"""One half step of stance: the inverted pendulum from one leg angle to another.

Between events the stance dynamics ``theta'' = sin(theta) - a cos(theta) +
sum_d s_d tau_d(theta)`` have a constant belt acceleration ``a`` and device
switches ``s_d``, so the speed is known in closed form (energy integral)::

    omega^2(theta) = omega_c^2 + 2 (cos theta_c - cos theta)
                     - 2 a (sin theta - sin theta_c) + 2 sum_d s_d (U_d(theta) - U_d(theta_c))

and only the duration ``integral dtheta / omega`` needs quadrature. Events
are belt-schedule knots (``a`` changes), the devices' switch-on times and
their instantaneous impulses (at an impulse of size ``m`` the speed jumps,
``omega_c -> omega_c + m``, and the energy integral restarts from there);
the device forces follow :mod:`locad_jax.model.forces` (torque, potential,
kinks, switch-on, impulses), whatever the device. A half step is a
loop over at most a static number of such segments (``Config.segments``), each
integrated with Gauss-Legendre quadrature (split at the forces' kinks); an
event inside a segment is located by Newton's method in theta on the
polynomial interpolant of the integrand through the quadrature nodes (a
power series in the node coordinate, evaluated by Horner's rule), and only
where some participant's segment holds one (:func:`locad_jax.numerics.lazy.when`). The loop
is a ``lax.while_loop`` that stops once the target angle is reached (under
``vmap``, once every participant has reached it): most half steps hold no
event and cost one segment. The work per segment is fixed-size, so the
function is vmappable and differentiable.

Derivatives: the half step carries its own forward-mode rule, because a while
loop cannot be transposed. By default the rule is plain forward mode through
the same segments as a ``lax.scan`` over all of them (equal values; under
``jax.grad`` it is transposed like any program). With
``config.half_step_jacobian`` the rule is instead the Jacobian of the outputs
with respect to the perturbed inputs, by forward mode on the primal values,
times the tangents: under ``jax.grad`` the Jacobian is part of the forward
pass and only that small product is transposed, which keeps reverse-mode
programs quick to compile (:mod:`locad_jax.population.differentiable` turns it on in
reverse mode). The values are the same either way.
"""

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..numerics import lazy, portable, trig
from . import schedule as sch


def _gauss(n: int):
    x, w = np.polynomial.legendre.leggauss(n)
    return jnp.asarray(x), jnp.asarray(w)


@functools.lru_cache(maxsize=None)
def _interpolant_matrices(n: int):
    """Maps from integrand values at the ``n`` Gauss nodes to power-series coefficients in
    ``u`` (the node coordinate on [-1, 1]) of their interpolant, ``(n, n)``, and of its
    antiderivative from ``u = -1``, ``(n, n + 1)``.

    The interpolant is the Legendre series through the nodes (coefficients
    ``(2k + 1)/2 sum_i w_i P_k(x_i) f_i``), rewritten in powers of ``u`` so
    that evaluating it is Horner's rule (a short elementwise chain that XLA
    fuses) instead of the three-term recurrence: fewer operations in a half
    step, and so a quicker compile. Numpy arrays (program constants).
    """
    x, w = np.polynomial.legendre.leggauss(n)
    V = np.stack([np.polynomial.legendre.Legendre.basis(k)(x) for k in range(n)])
    to_legendre = (2 * np.arange(n)[:, None] + 1) / 2 * w[None, :] * V          # (k, i)
    powers = np.zeros((n, n))                                                    # (k, j)
    for k in range(n):
        c = np.polynomial.legendre.leg2poly(np.eye(n)[k])
        powers[k, :len(c)] = c
    rate = to_legendre.T @ powers                                                # (i, j)
    j = np.arange(n)
    anti = np.zeros((n, n + 1))
    anti[:, 1:] = rate / (j + 1)
    anti[:, 0] = -(rate * (-1.0) ** (j + 1) / (j + 1)).sum(axis=1)
    return rate, anti


class _Law(NamedTuple):
    """Force law of one segment: omega^2 as a function of theta."""

    theta_c: jnp.ndarray
    w2_c: jnp.ndarray
    a: jnp.ndarray
    forces: tuple        # device stance forces
    on: tuple            # () float switch of each force in this segment

    def omega_sq(self, theta):
        w2 = (self.w2_c + 2.0 * (trig.cos(self.theta_c) - trig.cos(theta))
              - 2.0 * self.a * (trig.sin(theta) - trig.sin(self.theta_c)))
        for f, on in zip(self.forces, self.on):
            w2 = w2 + 2.0 * on * (f.potential(theta) - f.potential(self.theta_c))
        return w2

    def accel(self, theta):
        acc = trig.sin(theta) - self.a * trig.cos(theta)
        for f, on in zip(self.forces, self.on):
            acc = acc + on * f.torque(theta)
        return acc


def _edges(lo, hi, law: _Law):
    """Sub-intervals of [lo, hi] split at the forces' kinks: (S,) starts and ends."""
    if not law.forces:
        return jnp.stack([lo]), jnp.stack([hi])
    k = jnp.concatenate([f.kinks() for f in law.forces])
    k = jnp.clip(k if len(law.forces) == 1 else jnp.sort(k), lo, hi)
    e = jnp.concatenate([jnp.stack([lo]), k, jnp.stack([hi])])
    return e[:-1], e[1:]


class _Quad(NamedTuple):
    """Gauss-Legendre quadrature of 1/omega on sub-intervals [a_s, b_s]."""

    total: jnp.ndarray   # () duration over the whole range
    theta: jnp.ndarray   # (S, N) nodes
    w2: jnp.ndarray      # (S, N) omega^2 at the nodes
    inv: jnp.ndarray     # (S, N) 1/omega at the nodes
    a: jnp.ndarray       # (S,)
    b: jnp.ndarray       # (S,)


def _quadrature(lo, hi, law: _Law, n: int) -> _Quad:
    x, w = _gauss(n)
    a, b = _edges(lo, hi, law)
    half = 0.5 * (b - a)
    th = (0.5 * (a + b))[:, None] + half[:, None] * x[None, :]
    w2 = law.omega_sq(th)
    inv = portable.recip_sqrt(jnp.maximum(w2, 1e-300))
    total = jnp.sum(half[:, None] * w[None, :] * inv)
    return _Quad(total, th, w2, inv, a, b)


class _Interpolant(NamedTuple):
    """The polynomial interpolant of 1/omega through a quadrature's nodes, on each sub-interval."""

    a: jnp.ndarray       # (S,)
    b: jnp.ndarray       # (S,)
    rate: tuple          # N x (S,) power-series coefficients (in u, from u^0) of the interpolant
    anti: tuple          # N + 1 x (S,) the same of its antiderivative from u = -1

    def time_to(self, theta):
        """Duration from the range's start to ``theta``, and d/dtheta of it."""
        half = 0.5 * (self.b - self.a)
        safe = jnp.where(half > 0, half, 1.0)
        u = jnp.clip((theta - 0.5 * (self.a + self.b)) / safe, -1.0, 1.0)
        anti, rate = self.anti[-1], self.rate[-1]
        for c in self.anti[-2::-1]:      # Horner: elementwise, fuses into one loop
            anti = anti * u + c
        for c in self.rate[-2::-1]:
            rate = rate * u + c
        inside = (theta >= self.a) & (theta <= self.b) & (half > 0)
        n_in = jnp.maximum(jnp.sum(inside), 1)
        return jnp.sum(half * anti), jnp.sum(jnp.where(inside, rate, 0.0)) / n_in


def _interpolant(q: _Quad) -> _Interpolant:
    to_rate, to_anti = _interpolant_matrices(q.inv.shape[-1])
    return _Interpolant(q.a, q.b, jnp.unstack(q.inv @ to_rate, axis=1),
                        jnp.unstack(q.inv @ to_anti, axis=1))


def _min_omega_sq(lo, hi, w2_hi, law: _Law, q: _Quad):
    """Smallest omega^2 on [lo, hi] (``w2_hi`` at hi): nodes inside, ends, critical angle atan(a)."""
    crit = jnp.clip(trig.arctan(law.a), lo, hi)
    ends = jnp.minimum(jnp.minimum(law.w2_c, w2_hi), law.omega_sq(crit))
    inside = (q.theta >= lo) & (q.theta <= hi)
    return jnp.minimum(ends, jnp.min(jnp.where(inside, q.w2, jnp.inf)))


def _locate(lo, hi, dt, law: _Law, f: _Interpolant, iters: int):
    """Angle in [lo, hi] reached after time ``dt``: Newton on the interpolated duration."""
    om = jnp.sqrt(jnp.maximum(law.w2_c, 1e-300))
    th = jnp.clip(lo + om * dt + 0.5 * law.accel(lo) * dt * dt, lo, hi)
    for _ in range(iters):
        t, rate = f.time_to(th)
        # rate = 0 only on an empty range (a finished half step): no step, and no NaN
        # in the derivative of the discarded result
        ok = rate > 0
        th = jnp.clip(th - jnp.where(ok, (t - dt) / jnp.where(ok, rate, 1.0), 0.0), lo, hi)
    return th


class HalfStep(NamedTuple):
    """Result of a half step (scalars).

    Attributes:
      t: end time.
      omega: end speed d theta/dt.
      dy: foot displacement over the half step (integral of belt speed).
      fallen: the walker cannot reach the target angle.
    """

    t: jnp.ndarray
    omega: jnp.ndarray
    dy: jnp.ndarray
    fallen: jnp.ndarray


def half_step(theta0, omega0, t0, theta1, belt: int, schedule: sch.BeltSchedule,
              forces: tuple, config) -> HalfStep:
    """Integrate stance from angle ``theta0`` at time ``t0`` to ``theta1``.

    Args:
      theta0, omega0, t0: start angle (rad), speed (> 0) and time.
      theta1: target angle (> theta0).
      belt: belt under the stance foot (0 or 1), static.
      schedule: belt schedule.
      forces: device stance forces (each acting from its ``switch_on`` time).
      config: static configuration (``segments``, ``nodes``, ``newton_iters``,
        ``half_step_jacobian``).

    Returns:
      A :class:`HalfStep`.
    """
    return _half_step(theta0, omega0, t0, theta1, belt, schedule, tuple(forces), config)


def _integrate(theta0, omega0, t0, theta1, belt, schedule, forces, config,
               loop: str = "while") -> HalfStep:
    """The half step as a loop over at most ``config.half_step_segments`` segments.

    ``loop="while"`` stops as soon as the target angle is reached (under
    ``vmap``: when every participant has reached it), so a half step without an
    event costs one segment; ``"scan"`` always runs all of them (the same
    values: a finished half step is left unchanged), which reverse mode can
    transpose.
    """
    n_seg = config.half_step_segments
    fallen = ~(omega0 > 0.0) | ~(theta1 > theta0)
    state = _Segments(theta0, omega0 * omega0, t0, t0, jnp.zeros_like(t0), fallen, fallen)
    seg = functools.partial(_segment, theta1=theta1, belt=belt, schedule=schedule,
                            forces=tuple(forces), config=config, lazy_events=loop == "while")
    if loop == "while":
        def body(c):
            k, state = c[0], _unpack(*c[1:])
            return (k + 1, *_pack(seg(state, last=k == n_seg - 1)))

        out = jax.lax.while_loop(lambda c: (c[0] < n_seg) & ~_unpack(*c[1:]).done, body,
                                 (jnp.asarray(0, jnp.int32), *_pack(state)))
        state = _unpack(*out[1:])
    else:
        state, _ = jax.lax.scan(lambda c, k: (seg(c, last=k == n_seg - 1), None), state,
                                jnp.arange(n_seg, dtype=jnp.int32))
    return HalfStep(t=state.t_c, omega=jnp.sqrt(jnp.maximum(state.w2_c, 0.0)), dy=state.dy,
                    fallen=state.fallen)


class _Segments(NamedTuple):
    """What the half step carries from one segment to the next (scalars)."""

    theta_c: jnp.ndarray   # angle at the segment's start
    w2_c: jnp.ndarray      # omega^2 there
    t_c: jnp.ndarray       # time there
    t_phase: jnp.ndarray   # time from which the next event is sought
    dy: jnp.ndarray        # foot displacement so far
    fallen: jnp.ndarray
    done: jnp.ndarray      # reached theta1 (or fell)


def _pack(c: _Segments) -> tuple:
    """The loop's carry as two arrays, (..., 5) floats and (..., 2) flags: a while loop
    copies each of its initial values into a buffer of its own (one copy each)."""
    return (jnp.stack([c.theta_c, c.w2_c, c.t_c, c.t_phase, c.dy], axis=-1),
            jnp.stack([c.fallen, c.done], axis=-1))


def _unpack(floats, flags) -> _Segments:
    return _Segments(*jnp.unstack(floats, axis=-1), *jnp.unstack(flags, axis=-1))


def _segment(c: _Segments, theta1, belt, schedule, forces, config, last,
             lazy_events=False) -> _Segments:
    """Integrate from ``c.theta_c`` to ``theta1`` or to the next event, whichever comes
    first; in the ``last`` segment (() bool) events are ignored and ``theta1`` is reached.
    With ``lazy_events`` the event is located only where there is one
    (:func:`locad_jax.numerics.lazy.when`; not transposable)."""
    theta_c, w2_c, t_c, t_phase, dy, fallen, done = c
    a = sch.accel(schedule, t_phase, belt)
    on = tuple((t_phase >= f.switch_on).astype(t_c.dtype) for f in forces)
    law = _Law(theta_c, w2_c, a, tuple(forces), on)
    q = _quadrature(theta_c, theta1, law, config.nodes)
    t_full = q.total
    w2_full = law.omega_sq(theta1)
    fell_full = ~(_min_omega_sq(theta_c, theta1, w2_full, law, q) > 0.0)
    t_ev = sch.next_knot(schedule, t_phase)
    for f in forces:
        t_ev = jnp.where(t_phase < f.switch_on, jnp.minimum(t_ev, f.switch_on), t_ev)
    kicks = [f.next_impulse(t_phase) for f in forces]
    for t_k, _ in kicks:
        t_ev = jnp.minimum(t_ev, t_k)
    gap = t_ev - t_c
    event = ~last & (fell_full | (t_full > gap))

    def at_event(q):     # where the segment ends at the event: its angle, time, speed, fall
        f = _interpolant(q)
        theta_ev = _locate(theta_c, theta1, jnp.minimum(gap, t_full), law, f, config.newton_iters)
        w2_ev = law.omega_sq(theta_ev)
        return (theta_ev, f.time_to(theta_ev)[0], w2_ev,
                ~(_min_omega_sq(theta_c, theta_ev, w2_ev, law, q) > 0.0))

    whole = (theta1, t_full, w2_full, fell_full)
    theta_ev, t_part, w2_ev, fell_part = lazy.when(event & ~done, at_event, whole, q) \
        if lazy_events else at_event(q)
    theta_s = jnp.where(event, theta_ev, theta1)
    w2_s = jnp.where(event, w2_ev, w2_full)
    t_s = jnp.where(event, t_part, t_full)
    fell = jnp.where(event, fell_part, fell_full)
    finish = ~done & ~event
    # An impulse at the event: the speed jumps (theta is continuous).
    hit = event & ~fell
    for t_k, size in kicks:
        om = jnp.sqrt(jnp.maximum(w2_s, 0.0)) + size
        w2_s = jnp.where(hit & (t_k == t_ev), om * om, w2_s)
    active = ~done
    v0 = sch.speed(schedule, t_c, belt)
    dy = dy + jnp.where(active, v0 * t_s + 0.5 * a * t_s * t_s, 0.0)
    fallen = fallen | (active & fell)
    return _Segments(
        theta_c=jnp.where(active, theta_s, theta_c), w2_c=jnp.where(active, w2_s, w2_c),
        t_c=jnp.where(active, t_c + t_s, t_c), t_phase=jnp.where(active & ~finish, t_ev, t_phase),
        dy=dy, fallen=fallen, done=done | finish | fallen)


@functools.partial(jax.custom_jvp, nondiff_argnums=(4, 7))
def _half_step(theta0, omega0, t0, theta1, belt, schedule, forces, config) -> HalfStep:
    return _integrate(theta0, omega0, t0, theta1, belt, schedule, forces, config, loop="while")


def _half_step_jvp(belt, config, primals, tangents):
    """Tangents of (t, omega, dy): plain forward mode through the scan over segments
    (transposable), or with ``config.half_step_jacobian`` the explicit Jacobian by
    forward mode times the input tangents (only that product is transposed)."""
    is_zero = lambda x: isinstance(x, jax.custom_derivatives.SymbolicZero)  # noqa: E731
    leaves, tree = jax.tree_util.tree_flatten(primals)
    t_leaves = jax.tree_util.tree_leaves(tangents, is_leaf=is_zero)
    assert len(t_leaves) == len(leaves), "one tangent per input leaf"
    live = [i for i, t in enumerate(t_leaves) if not is_zero(t)]
    float0 = lambda out: np.zeros(np.shape(out.fallen), jax.dtypes.float0)  # noqa: E731
    if not live:
        out = _integrate(*primals[:4], belt, *primals[4:], config)
        zero = jnp.zeros_like(out.t)
        return out, HalfStep(zero, zero, zero, float0(out))

    def run(*xs, loop):
        full = list(leaves)
        for i, x in zip(live, xs):
            full[i] = x
        th0, om0, t0, th1, schedule, forces = jax.tree_util.tree_unflatten(tree, full)
        return _integrate(th0, om0, t0, th1, belt, schedule, forces, config, loop=loop)

    x_live = tuple(leaves[i] for i in live)
    if not config.half_step_jacobian:
        return jax.jvp(functools.partial(run, loop="scan"), x_live,
                       tuple(t_leaves[i] for i in live))

    def stacked(*xs):
        out = run(*xs, loop="while")
        return jnp.stack([out.t, out.omega, out.dy]), out

    jacs, out = jax.jacfwd(stacked, argnums=tuple(range(len(live))), has_aux=True)(*x_live)
    tan = sum(jnp.tensordot(J, t_leaves[i], axes=jnp.ndim(leaves[i]))
              for J, i in zip(jacs, live))
    return out, HalfStep(tan[0], tan[1], tan[2], float0(out))


_half_step.defjvp(_half_step_jvp, symbolic_zeros=True)
