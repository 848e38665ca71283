"""Relaxations of the hard switches (locad_jax.numerics.relax) and the derivative API (locad_jax.population.differentiable)."""

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import locad_jax as lj
from locad_jax.population import differentiable as D
from locad_jax.population import loop
from locad_jax.model import halfstep
from locad_jax.model.components import learner
from locad_jax.model.components import memory
from locad_jax.workflows.protocols import CLASSIC_SPLIT_BELT

TEMPS = (1e-2, 1e-3, 1e-4)


# ---------------------------------------------------------------- relaxation, per switch (fast)

def _memory_inputs(seed):
    rng = np.random.default_rng(seed)
    return dict(M=rng.normal(0, 0.02, (8, 2)), e=rng.normal(0, 0.01, 2),
                p_good=lj.constants.DEFAULT_P + rng.normal(0, 1e-3, 8), g=rng.normal(0, 1.0, 8),
                last_J=0.05 + 0.01 * (seed - 2), J=lj.Params().nominal_energy + 0.002 * (seed - 2),
                lr=1e-4 * (1 + seed))


@functools.partial(jax.jit, static_argnames=("T", "exact"))
def _switches(x, T, exact=False):
    """Every relaxable switch's output at temperature T; ``exact``: the calls without ``relax``."""
    params = lj.Params()
    kw = {} if exact else dict(relax=T)
    state = memory.MemoryState(x["M"], x["e"], jnp.asarray([-0.45, -0.3]))
    p0 = jnp.asarray(lj.constants.DEFAULT_P)
    mu = memory.use(state, x["p_good"], x["g"], p0, params, **kw)
    mu_gate = memory.use(state, x["p_good"], x["g"], p0, params, last_J=x["last_J"], **kw)
    formed = memory.form(state, mu, 5, x["p_good"], x["J"], p0, params, False, **kw)
    step = learner.gradient_step(x["g"], x["lr"], 2e-4 * math.sqrt(8), *kw.values())
    return jnp.concatenate([jnp.ravel(mu.dm), jnp.ravel(mu_gate.dm), jnp.ravel(formed.M),
                            jnp.ravel(formed.e), jnp.ravel(step)])


@pytest.mark.parametrize("seed", range(5))
def test_switches_converge_to_exact(seed):
    x = _memory_inputs(seed)
    exact = np.asarray(_switches(x, 0.0, exact=True))
    assert np.array_equal(np.asarray(_switches(x, 0.0)), exact)     # T = 0: the release, bitwise
    errs = [np.max(np.abs(np.asarray(_switches(x, T)) - exact)) for T in TEMPS]
    assert errs[0] > 0                                                # relaxed is another model
    assert errs[2] <= errs[1] <= errs[0] and errs[2] < errs[0]
    # At T = 1e-4 a sigmoid is off by exp(-margin / (T scale)) and the smooth clip's factor by
    # at most T ln 2 = 7e-5 relative; 1e-3 of the outputs' scale is a loose bound on both.
    assert errs[2] < 1e-3 * np.max(np.abs(exact))


@functools.partial(jax.jit, static_argnames=("cfg",))
def _update(st, s, p, s2, params, cfg):
    return learner.update(st, 40, s, p, s2, 0.3, False, params, cfg)


def test_prediction_error_gate_relaxed():
    rng = np.random.default_rng(1)
    cfg = lj.Config(prediction_error_gate=True)
    rows = jnp.asarray(rng.normal(0, 1e-2, (cfg.window, learner.ROW)))
    st = learner.from_window(jnp.zeros(8), rows)
    s, s2 = jnp.asarray(rng.normal(0, 0.1, 5)), jnp.asarray(rng.normal(0, 0.1, 5))
    p = jnp.asarray(rng.normal(0, 0.1, 8))
    _, resid = _update(st, s, p, s2, lj.params.as_arrays(lj.Params()), cfg)
    for factor, want_open in ((0.99, False), (1.01, True)):    # threshold just below / above |residual|
        params = lj.params.as_arrays(lj.Params(prediction_error_threshold=float(abs(resid)) * factor))
        exact, _ = _update(st, s, p, s2, params, cfg)
        assert bool(jnp.any(exact.g != 0)) == want_open
        errs = [float(jnp.max(jnp.abs(_update(st, s, p, s2, params, cfg.replace(relax=T))[0].g
                                      - exact.g))) for T in (1e-2, 1e-4)]
        assert errs[1] < errs[0]
    # An infinite threshold (the default) leaves the relaxed gate open.
    inf = lj.params.as_arrays(lj.Params())
    np.testing.assert_array_equal(_update(st, s, p, s2, inf, cfg.replace(relax=1e-2))[0].g,
                                  _update(st, s, p, s2, inf, lj.Config())[0].g)


def test_relaxed_switches_have_finite_gradients():
    params = lj.Params()
    x = _memory_inputs(0)
    state = memory.MemoryState(jnp.asarray(x["M"]), jnp.asarray(x["e"]), jnp.asarray([-0.45, -0.3]))
    p0 = jnp.asarray(lj.constants.DEFAULT_P)
    g = jnp.asarray(x["g"])

    def f(y):   # at the singular points: last_J = inf, a zero gradient step, a zero radius
        mu = memory.use(state, x["p_good"] * y, g, p0, params, last_J=jnp.inf, relax=1e-2)
        m = memory.form(state, mu, 5, x["p_good"], y * 0.05, p0, params, False, relax=1e-2)
        return (jnp.sum(mu.dm) + jnp.sum(m.M) + jnp.sum(learner.gradient_step(g * 0.0 * y, 1e-4, 0.1, 1e-2))
                + jnp.sum(learner.gradient_step(g * y, 1e-4, 0.0, 1e-2)))

    assert np.isfinite(float(jax.jit(jax.grad(f))(1.0)))


@pytest.mark.parametrize("bad", [-1e-3, float("nan"), float("inf"), "warm"])
def test_config_relax_rejected(bad):
    with pytest.raises(ValueError, match="relax"):
        lj.Config(relax=bad)


# ---------------------------------------------------------------- the half step's Jacobian rule (fast)

def _half_step_inputs():
    """A half step across a belt-speed change (an event inside it), and its config."""
    sched = lj.schedule.make_schedule([[0.0, -0.35, -0.35], [0.4, -0.35, -0.35], [0.9, -0.7, -0.35]])
    cfg = lj.Config(segments=3)
    x = dict(theta0=jnp.asarray(-0.3), omega0=jnp.asarray(0.33), t0=jnp.asarray(0.2),
             theta1=jnp.asarray(0.0), v=sched.v)
    return sched, cfg, x


def _half_step_out(x, sched, cfg, jacobian):
    h = halfstep.half_step(x["theta0"], x["omega0"], x["t0"], x["theta1"], 0,
                           sched._replace(v=x["v"]), (), cfg.replace(half_step_jacobian=jacobian))
    return jnp.stack([h.t, h.omega, h.dy])


def test_half_step_jacobian_rule_equals_autodiff():
    """Config(half_step_jacobian=True): the same values, and the same jvp and vjp as plain autodiff."""
    sched, cfg, x = _half_step_inputs()
    plain = functools.partial(_half_step_out, sched=sched, cfg=cfg, jacobian=False)
    dense = functools.partial(_half_step_out, sched=sched, cfg=cfg, jacobian=True)
    np.testing.assert_array_equal(np.asarray(dense(x)), np.asarray(plain(x)))
    rng = np.random.default_rng(0)
    tangent = jax.tree_util.tree_map(lambda a: jnp.asarray(rng.normal(size=np.shape(a))), x)
    _, jp = jax.jvp(plain, (x,), (tangent,))
    _, jd = jax.jvp(dense, (x,), (tangent,))
    # Both are forward mode through the same segments; the rule sums Jacobian x tangent in
    # another order (rounding ~ n eps of the terms); 1e-12 is ~5e3 eps, a loose bound.
    np.testing.assert_allclose(np.asarray(jd), np.asarray(jp), rtol=1e-12, atol=1e-14)
    assert np.all(np.asarray(jp) != 0.0)
    ct = jnp.asarray([1.0, -2.0, 0.5])
    gp = jax.grad(lambda z: jnp.dot(ct, plain(z)))(x)
    gd = jax.grad(lambda z: jnp.dot(ct, dense(z)))(x)
    for k in x:
        # Same: the two transposes differ only in the order of their sums (rounding).
        np.testing.assert_allclose(np.asarray(gd[k]), np.asarray(gp[k]), rtol=1e-12, atol=1e-14)
    assert float(jnp.abs(gd["v"][2, 0])) > 0.0          # the belt speed after the change matters
    # Only the perturbed inputs count: a constant schedule has no tangent.
    g1 = jax.grad(lambda w: jnp.dot(ct, dense(dict(x, omega0=w))))(x["omega0"])
    # Only the summation over live tangents differs: rounding, ~eps; 1e-12 is loose.
    np.testing.assert_allclose(float(g1), float(gp["omega0"]), rtol=1e-12)


def test_half_step_while_loop_equals_the_scan_and_differentiates_through_finished_segments():
    """The half step's value comes from a while loop that stops at the target angle
    (one segment without an event); its derivative from the scan over all
    segments, whose segments after the end are empty. Same values bitwise, and a
    finite reverse-mode derivative equal to central differences."""
    sched = lj.schedule.make_schedule([[0.0, -0.35, -0.35]])
    cfg = lj.Config(segments=3)
    args = (jnp.asarray(-0.3), jnp.asarray(0.33), jnp.asarray(0.2), jnp.asarray(0.0))
    outs = [halfstep._integrate(*args, 0, sched, (), cfg, loop=loop) for loop in ("while", "scan")]
    for a, b in zip(*outs):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))

    def t_end(omega0):
        return halfstep.half_step(args[0], omega0, args[2], args[3], 0, sched, (), cfg).t

    g = float(jax.grad(t_end)(args[1]))
    h = 1e-6
    fd = float((t_end(args[1] + h) - t_end(args[1] - h)) / (2 * h))
    assert np.isfinite(g) and g < 0.0        # faster start, shorter half step
    # Central difference, h = 1e-6 on a smooth half step (no event): truncation
    # h^2 t'''/6 ~ 1e-12, rounding eps |t| / h ~ 2e-10 relative; 1e-6 is a loose bound.
    np.testing.assert_allclose(g, fd, rtol=1e-6)


def test_config_half_step_jacobian_rejected():
    with pytest.raises(ValueError, match="half_step_jacobian"):
        lj.Config(half_step_jacobian=1)


# ---------------------------------------------------------------- API input checks (fast, no compile)

def _objective(result):
    return result.records["J"][:, -1]


def _gf(**kw):
    args = dict(schedule=CLASSIC_SPLIT_BELT.schedule(), config=lj.Config(n_strides=20, record=("J",)))
    args.update(kw)
    names = args.pop("names", ["learning_rate"])
    return D.gradient_function(_objective, names, **args)


@pytest.mark.parametrize("kw, field", [
    (dict(names=["learning_rat"]), "names"), (dict(names=[]), "names"),
    (dict(names=["learning_rate", "learning_rate"]), "names"),
    (dict(mode="backward"), "mode"), (dict(block=0), "block"), (dict(block=21), "block"),
    (dict(block=True), "block"),
    (dict(block=2.5), "block"), (dict(participants=0), "participants"),
])
def test_bad_input(kw, field):
    with pytest.raises(ValueError, match=field):
        _gf(**kw)


def test_flattening_and_auto_mode():
    gf = _gf(names=["gains", "body.foot_mass", "learning_rate"])
    assert gf.labels[:2] == ("gains[0,0]", "gains[0,1]") and gf.labels[7] == "gains[1,3]"
    assert gf.labels[8:] == ("body.foot_mass[0]", "body.foot_mass[1]", "learning_rate")
    assert gf.mode == "reverse"                        # 11 entries > FORWARD_MAX_ENTRIES
    back = gf.unflatten(gf.x0)
    np.testing.assert_array_equal(back["gains"], lj.Params().gains)
    assert back["body.foot_mass"].shape == (2,) and back["learning_rate"].shape == ()
    assert _gf().mode == "forward" and _gf().config.devices == ()
    # A device group is differentiated where the device is selected, even at magnitude 0;
    # never switched on by being named.
    with pytest.raises(ValueError, match="names: 'exo.magnitude' belongs to component 'exo'"):
        _gf(names=["exo.magnitude"])
    selected = _gf(names=["exo.magnitude"], config=lj.Config(n_strides=20, record=("J",),
                                                               devices=("exo",)))
    assert selected.config.devices == ("exo",)


class _ToyCarry(NamedTuple):
    i: jnp.ndarray
    x: jnp.ndarray
    fallen: jnp.ndarray
    fall_stride: jnp.ndarray


def _toy_stride(c, z, params, schedule, p_default, config):
    """A cheap stand-in for the stride (a nonlinear map driven by noise)."""
    x = jnp.tanh(params * c.x + z.explore[:2]) + 0.1 * jnp.sin(c.x[::-1])
    return c._replace(i=c.i + 1, x=x), {"x": x, "i": c.i}


@pytest.mark.parametrize("n, block, every", [(30, 8, 1), (31, 6, 3)])
def test_checkpointed_blocks_equal_plain_scan_in_reverse_mode(n, block, every):
    """The block scan (checkpointed bodies, a remainder block) = a plain scan, value and jax.grad."""
    cfg = lj.Config(n_strides=n, record_every=every)
    noise = lj.noise.draw_many(jax.random.key(0), n)
    c0 = _ToyCarry(jnp.asarray(0, jnp.int32), jnp.asarray([0.1, -0.2]), jnp.asarray(False),
                   jnp.asarray(-1, jnp.int32))

    def blocks(a):
        r = loop.run(None, a, None, None, c0, noise, cfg, checkpoint=block, step=_toy_stride)
        return jnp.sum(r.records["x"] ** 2) + jnp.sum(r.carry.x), r

    def plain(a):
        c, recs = jax.lax.scan(lambda c, z: _toy_stride(c, z, a, None, None, cfg), c0, noise)
        return jnp.sum(recs["x"][::every] ** 2) + jnp.sum(c.x)

    a = jnp.asarray(0.9)
    (v, r), g = jax.value_and_grad(blocks, has_aux=True)(a)
    np.testing.assert_array_equal(np.asarray(r.records["i"]), np.arange(0, n, every))
    np.testing.assert_array_equal(np.asarray(r.stride), np.arange(0, n, every))
    # The same 30 or 31 squares summed in another grouping: n eps ~ 7e-15 relative.
    np.testing.assert_allclose(v, plain(a), rtol=1e-14)
    # Same chain rule through recomputed (checkpointed) blocks: rounding of a 31-step
    # chain of a contracting map, ~n eps; 1e-12 is a loose bound on it.
    np.testing.assert_allclose(g, jax.grad(plain)(a), rtol=1e-12)
    assert float(g) != 0.0


# ---------------------------------------------------------------- whole runs (slow: compiles)

N, P, BLOCK = 60, 2, 16           # 3 checkpointed blocks of 16 and a remainder of 12 (window: 30)
T_GRAD = 1e-2


@pytest.fixture(scope="module")
def schedule():
    return CLASSIC_SPLIT_BELT.schedule()


RUN_CFG = lj.Config(n_strides=N, record=("p_good", "memory_M", "theta_end", "J"))


@pytest.fixture(scope="module")
def exact_run(schedule):
    return lj.simulate_population(lj.participant_keys(5, P), lj.Params(), schedule, RUN_CFG)


@pytest.mark.slow
def test_forward_mode_is_the_derivative_of_a_rough_relaxed_objective(schedule):
    """Forward mode on the relaxed model is the derivative: central differences converge to
    it as the step shrinks, but over larger steps the objective's slope is orders of
    magnitude smaller: the relaxed landscape is rough on a scale of 1e-7 relative
    (the numbers: docs/DIFFERENTIABLE.md)."""
    cfg = lj.Config(n_strides=40, record=("J", "p_good"), relax=T_GRAD)
    obj = lambda r: r.records["J"][:, -5:].mean(axis=1) + 1e3 * r.records["p_good"][:, -1, 0]  # noqa: E731
    gf = D.gradient_function(obj, ["exploration"], schedule=schedule, config=cfg, seed=3,
                             participants=P)
    assert gf.mode == "forward"
    x0 = gf.x0
    v, g = gf(x0)

    def fd(rel):
        h = rel * x0[0]
        return (float(gf.value(x0 + h)) - float(gf.value(x0 - h))) / (2 * h)

    assert np.isfinite(float(v))
    # Here: FD at h = 1e-7 x exploration is 2.5% off the derivative (truncation on a
    # landscape rough at 1e-7, docs/DIFFERENTIABLE.md); 0.05 is twice that, not derived.
    np.testing.assert_allclose(fd(1e-7), float(g[0]), rtol=0.05)
    # Measured ratio 6.2e5 / 492 = 1.3e3 (docs/DIFFERENTIABLE.md); 100 is 12x below it.
    assert abs(float(g[0])) > 100 * abs(fd(1e-3))       # rough: the local slope is not the trend


@pytest.mark.slow
def test_checkpointed_run_equals_plain_run(schedule, exact_run):
    """The checkpointed block scan (3 blocks of 16 and a remainder of 12) = simulate_population."""
    cfg = lj.resolve(RUN_CFG, schedule, lj.Params())
    run = jax.jit(lambda k: D.simulate_population_checkpointed(k, lj.Params(), schedule, cfg,
                                                               block=BLOCK))
    res = run(lj.participant_keys(5, P))
    for k in RUN_CFG.record:
        # Another program (a checkpointed block scan) over the same strides: rounding may
        # differ by an ulp where XLA fuses differently, and the learner's fits amplify it
        # to ~1e-12 relative in states and controllers and ~1e-8 in memory_M
        # (test_core._close's derivation): its bounds, 1e-9 and 1e-5.
        loose = k == "memory_M"
        np.testing.assert_allclose(np.asarray(res.records[k]), np.asarray(exact_run.records[k]),
                                   rtol=1e-5 if loose else 1e-9, atol=1e-9 if loose else 1e-12)
    np.testing.assert_array_equal(np.asarray(res.stride), np.asarray(exact_run.stride))


@pytest.mark.slow
def test_reverse_mode_equals_forward_mode(schedule):
    """Reverse mode (checkpointed blocks, half steps through their Jacobians) = forward mode."""
    cfg = lj.Config(n_strides=N, record=("J", "p_good"))
    obj = lambda r: r.records["J"][:, -5:].mean(axis=1) + 1e3 * r.records["p_good"][:, -1, 0]  # noqa: E731
    kw = dict(schedule=schedule, config=cfg, seed=3, participants=P)
    names = ["exploration", "learning_rate"]
    fwd = D.gradient_function(obj, names, mode="forward", **kw)
    rev = D.gradient_function(obj, names, mode="reverse", block=N // 3, **kw)   # no remainder
    assert rev.config.half_step_jacobian and not fwd.config.half_step_jacobian
    (vf, gf), (vr, gr) = fwd(), rev()
    # The same primal strides in two programs (jacfwd; checkpointed blocks): an ulp of
    # difference where XLA fuses differently grows through the learner's fits to ~1e-12
    # relative (test_core._close), and p_good enters x 1e3: 1e-9 is that bound.
    np.testing.assert_allclose(float(vr), float(vf), rtol=1e-9)
    assert np.all(np.asarray(gf) != 0.0)
    # Same chain rule, transposed: products over 60 strides in another order; the tangents
    # grow (rough objective, ~1e7), so rounding is eps x that growth; 1e-8 is a loose bound,
    # an error in the transposition would be O(1).
    np.testing.assert_allclose(np.asarray(gr), np.asarray(gf), rtol=1e-8)


@pytest.mark.slow
def test_relaxed_run_converges_to_exact(schedule, exact_run):
    """At a small enough temperature the whole run is the exact one. Not uniformly: at 1e-6 a
    memory-formation decision whose margin is below the relaxation's width still changes the
    60-stride run; at 1e-9 no decision is that close (docs/DIFFERENTIABLE.md)."""
    soft = lj.simulate_population(lj.participant_keys(5, P), lj.Params(), schedule,
                                  RUN_CFG.replace(relax=1e-9))
    gap = max(float(np.max(np.abs(np.asarray(soft.records[k]) - np.asarray(exact_run.records[k]))))
              for k in RUN_CFG.record)
    # At T = 1e-9 a switch moves only within ~1e-8 of its margin (measured gap 1.4e-17,
    # docs/DIFFERENTIABLE.md); 1e-12 is far above it, far below a flipped decision (5e-4).
    assert gap < 1e-12
