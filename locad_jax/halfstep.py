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
the device forces follow :mod:`locad_jax.devices.base` (torque, potential,
kinks, switch-on, optional impulses), whatever the device. A half step is split into a fixed,
static number of such segments (``Config.segments``; two or more before the
last share one ``lax.scan`` body, so the program does not grow with them), each integrated with
Gauss-Legendre quadrature (split at the forces' kinks), and
an event inside a segment is located by Newton's method in theta on the
polynomial interpolant of the integrand through the quadrature nodes (a
power series in the node coordinate, evaluated by Horner's rule). All work
is fixed-size, so the function is smooth, vmappable and differentiable.

Reverse mode: transposing this unrolled, branch-free program is what makes
``jax.grad`` through a stride slow to compile (minutes, against seconds for
forward mode). With ``config.half_step_jacobian`` the half step carries its
own derivative rule instead: the Jacobian of its outputs with respect to its
perturbed inputs, by forward mode on the primal values, times the tangents.
Under ``jax.grad`` the Jacobian is part of the forward pass and only the small
product is transposed. The values are the same; only the derivative's route
differs (:mod:`locad_jax.differentiable` turns it on in reverse mode).
"""

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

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
    fuses) instead of the three-term recurrence: a third fewer operations in
    a half step, and so a quicker compile. Numpy arrays (program constants).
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
        w2 = (self.w2_c + 2.0 * (jnp.cos(self.theta_c) - jnp.cos(theta))
              - 2.0 * self.a * (jnp.sin(theta) - jnp.sin(self.theta_c)))
        for f, on in zip(self.forces, self.on):
            w2 = w2 + 2.0 * on * (f.potential(theta) - f.potential(self.theta_c))
        return w2

    def accel(self, theta):
        acc = jnp.sin(theta) - self.a * jnp.cos(theta)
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
    a: jnp.ndarray       # (S,)
    b: jnp.ndarray       # (S,)
    rate: tuple          # N x (S,) power-series coefficients (in u, from u^0) of the interpolant of 1/omega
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


def _quadrature(lo, hi, law: _Law, n: int, interp: bool = False) -> _Quad:
    x, w = _gauss(n)
    a, b = _edges(lo, hi, law)
    half = 0.5 * (b - a)
    th = (0.5 * (a + b))[:, None] + half[:, None] * x[None, :]
    w2 = law.omega_sq(th)
    inv = 1.0 / jnp.sqrt(jnp.maximum(w2, 1e-300))
    total = jnp.sum(half[:, None] * w[None, :] * inv)
    rate = anti = None
    if interp:
        to_rate, to_anti = _interpolant_matrices(n)
        # (sums of products rather than matrix products: they fuse with the rest)
        rate = jnp.unstack(jnp.sum(inv[:, :, None] * to_rate[None], axis=1), axis=1)
        anti = jnp.unstack(jnp.sum(inv[:, :, None] * to_anti[None], axis=1), axis=1)
    return _Quad(total, th, w2, a, b, rate, anti)


def _min_omega_sq(lo, hi, w2_hi, law: _Law, q: _Quad):
    """Smallest omega^2 on [lo, hi] (``w2_hi`` at hi): nodes inside, ends, critical angle atan(a)."""
    crit = jnp.clip(jnp.arctan(law.a), lo, hi)
    ends = jnp.minimum(jnp.minimum(law.w2_c, w2_hi), law.omega_sq(crit))
    inside = (q.theta >= lo) & (q.theta <= hi)
    return jnp.minimum(ends, jnp.min(jnp.where(inside, q.w2, jnp.inf)))


def _locate(lo, hi, dt, law: _Law, q: _Quad, iters: int):
    """Angle in [lo, hi] reached after time ``dt``: Newton on the interpolated duration."""
    om = jnp.sqrt(jnp.maximum(law.w2_c, 1e-300))
    th = jnp.clip(lo + om * dt + 0.5 * law.accel(lo) * dt * dt, lo, hi)
    for _ in range(iters):
        t, rate = q.time_to(th)
        th = jnp.clip(th - (t - dt) / rate, lo, hi)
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
      config: static configuration (``segments``, ``nodes``, ``newton_iters``).

    Returns:
      A :class:`HalfStep`.
    """
    if config.half_step_jacobian:
        return _dense(theta0, omega0, t0, theta1, belt, schedule, tuple(forces), config)
    return _integrate(theta0, omega0, t0, theta1, belt, schedule, forces, config)


def _integrate(theta0, omega0, t0, theta1, belt, schedule, forces, config) -> HalfStep:
    n_seg = config.half_step_segments
    fallen = ~(omega0 > 0.0) | ~(theta1 > theta0)
    state = _Segments(theta0, omega0 * omega0, t0, t0, jnp.zeros_like(t0), fallen, fallen)
    seg = functools.partial(_segment, theta1=theta1, belt=belt, schedule=schedule,
                            forces=tuple(forces), config=config)
    if n_seg > 2:   # the middle segments are one loop body: compile time independent of n_seg
        state, _ = jax.lax.scan(lambda c, _: (seg(c, last=False), None), state, None,
                                length=n_seg - 1)
    elif n_seg == 2:
        state = seg(state, last=False)
    state = seg(state, last=True)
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


def _segment(c: _Segments, theta1, belt, schedule, forces, config, last: bool) -> _Segments:
    """Integrate from ``c.theta_c`` to ``theta1`` or to the next event, whichever comes first."""
    theta_c, w2_c, t_c, t_phase, dy, fallen, done = c
    impulsive = [f for f in forces if hasattr(f, "next_impulse")]
    a = sch.accel(schedule, t_phase, belt)
    on = tuple((t_phase >= f.switch_on).astype(t_c.dtype) for f in forces)
    law = _Law(theta_c, w2_c, a, tuple(forces), on)
    q = _quadrature(theta_c, theta1, law, config.nodes, interp=not last)
    t_full = q.total
    w2_full = law.omega_sq(theta1)
    fell_full = ~(_min_omega_sq(theta_c, theta1, w2_full, law, q) > 0.0)
    if last:
        finish, theta_s, t_s, fell, w2_s = ~done, theta1, t_full, fell_full, w2_full
        t_ev = t_phase
    else:
        t_ev = sch.next_knot(schedule, t_phase)
        for f in forces:
            t_ev = jnp.where(t_phase < f.switch_on, jnp.minimum(t_ev, f.switch_on), t_ev)
        kicks = [f.next_impulse(t_phase) for f in impulsive]
        for t_k, _ in kicks:
            t_ev = jnp.minimum(t_ev, t_k)
        gap = t_ev - t_c
        event = fell_full | (t_full > gap)
        theta_ev = _locate(theta_c, theta1, jnp.minimum(gap, t_full), law, q, config.newton_iters)
        t_part, _ = q.time_to(theta_ev)
        w2_ev = law.omega_sq(theta_ev)
        fell_part = ~(_min_omega_sq(theta_c, theta_ev, w2_ev, law, q) > 0.0)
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
def _dense(theta0, omega0, t0, theta1, belt, schedule, forces, config) -> HalfStep:
    return _integrate(theta0, omega0, t0, theta1, belt, schedule, forces, config)


def _dense_jvp(belt, config, primals, tangents):
    """Tangents of (t, omega, dy) as (explicit Jacobian by forward mode) x (input tangents)."""
    is_zero = lambda x: isinstance(x, jax.custom_derivatives.SymbolicZero)  # noqa: E731
    leaves, tree = jax.tree_util.tree_flatten(primals)
    t_leaves = jax.tree_util.tree_leaves(tangents, is_leaf=is_zero)
    assert len(t_leaves) == len(leaves), "one tangent per input leaf"
    live = [i for i, t in enumerate(t_leaves) if not is_zero(t)]
    if not live:
        out = _integrate(*primals[:4], belt, *primals[4:], config)
        zero = jnp.zeros_like(out.t)
        return out, HalfStep(zero, zero, zero, np.zeros(np.shape(out.fallen), jax.dtypes.float0))

    def run(*xs):
        full = list(leaves)
        for i, x in zip(live, xs):
            full[i] = x
        th0, om0, t0, th1, schedule, forces = jax.tree_util.tree_unflatten(tree, full)
        out = _integrate(th0, om0, t0, th1, belt, schedule, forces, config)
        return jnp.stack([out.t, out.omega, out.dy]), out

    jacs, out = jax.jacfwd(run, argnums=tuple(range(len(live))), has_aux=True)(
        *(leaves[i] for i in live))
    tan = sum(jnp.tensordot(J, t_leaves[i], axes=jnp.ndim(leaves[i]))
              for J, i in zip(jacs, live))
    fallen_dot = np.zeros(np.shape(out.fallen), jax.dtypes.float0)
    return out, HalfStep(tan[0], tan[1], tan[2], fallen_dot)


_dense.defjvp(_dense_jvp, symbolic_zeros=True)
