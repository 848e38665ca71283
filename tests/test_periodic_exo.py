"""The periodic exoskeleton (Fig. 2d): impulses in the half step, the phase input, the claims.

Non-slow: the device is absent by default (walker bitwise unchanged), an
impulse adds its speed jump at its time (against an independent ODE
solution), validation, event counting, the phase measure. Slow: the claims
of Fig. 2d on 16 participants per experiment (one shared run each).
"""

import functools
import math

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from locad_jax.model import config as cfg
from locad_jax.model import constants as C
from locad_jax.workflows import experiments
from locad_jax.model import halfstep
from locad_jax.model import walker
from locad_jax.model import schedule as sch
from locad_jax.model.config import Config
from locad_jax.model.controller import Controls
from locad_jax.model import registry
from locad_jax.model.components.devices import periodic
from locad_jax.model.components.devices.periodic import ImpulseTrain, PeriodicExoskeleton
from locad_jax.model.params import Params, replace_params, validate_params

import seeds

TIED = sch.make_schedule([[0.0, -0.35, -0.35]])
CONFIG = cfg.resolve(Config(), TIED, Params())


def _train(size, t_first, period=100.0):
    f = jnp.asarray
    return ImpulseTrain(f(size), f(period), f(t_first), f(-math.inf))


def _state():
    return jnp.asarray(C.INITIAL_STATE, dtype=jnp.float64)


def _controls():
    return Controls(jnp.asarray(C.DEFAULT_P[0]), jnp.asarray(C.DEFAULT_P[2]))


def test_default_params_have_no_periodic_exoskeleton():
    """Not selected, with magnitude 0 (whatever the other fields): the device is not used at
    all; a non-zero magnitude without it selected is an error naming both."""
    p = replace_params(Params(), **{"exo_periodic.period": 3.5, "exo_periodic.phase": 0.3,
                                    "exo_periodic.phase_gain": [0.5, 0.1]})
    assert cfg.resolve(Config(), TIED, p) == CONFIG
    assert "exo_periodic" not in CONFIG.devices
    with pytest.raises(ValueError, match="params exo_periodic: .*'exo_periodic'.*devices"):
        cfg.resolve(Config(), TIED, replace_params(p, **{"exo_periodic.magnitude": 0.01}))


def test_zero_magnitude_impulse_train_leaves_the_step_bitwise_unchanged():
    """Even when forced into the step, a magnitude-0 train changes no bit of the walker."""
    conf = CONFIG.replace(segments=CONFIG.segments + 2)
    base = walker.step(_state(), _controls(), jnp.asarray(0.0), True,
                       walker.Environment(TIED), 0.0, conf)
    with_dev = walker.step(_state(), _controls(), jnp.asarray(0.0), True,
                           walker.Environment(TIED, (_train(0.0, 0.3, 1.0),)), 0.0, conf)
    for a, b in zip(base[0], with_dev[0]):
        assert np.asarray(a).tobytes() == np.asarray(b).tobytes()
    for a, b in zip(base[1], with_dev[1]):
        assert np.asarray(a).tobytes() == np.asarray(b).tobytes()


def _reference_half_step(theta0, omega0, t0, theta1, t_kick, m):
    """Independent solution: theta'' = sin(theta) (tied belts), omega += m at t_kick."""
    rhs = lambda t, x: [x[1], math.sin(x[0])]          # noqa: E731
    reach = lambda t, x: x[0] - theta1                  # noqa: E731
    reach.terminal, reach.direction = True, 1
    a = solve_ivp(rhs, (t0, t_kick), [theta0, omega0], rtol=1e-12, atol=1e-13, events=reach)
    assert a.status == 0, "the test's impulse must come before the target angle"
    th, om = a.y[:, -1]
    b = solve_ivp(rhs, (t_kick, t_kick + 10.0), [th, om + m], rtol=1e-12, atol=1e-13,
                  events=reach)
    return b.t_events[0][0], b.y_events[0][0][1], th


@pytest.mark.parametrize("frac", [0.2, 0.7])
def test_an_impulse_adds_its_speed_at_its_time(frac):
    """A half step with an impulse equals the ODE solution with the jump at that time."""
    theta0, omega0, theta1, m = 0.0, 0.31, 0.33, 0.04
    free = halfstep.half_step(jnp.asarray(theta0), jnp.asarray(omega0), jnp.asarray(0.0),
                              jnp.asarray(theta1), 0, TIED, (), CONFIG)
    t_kick = frac * float(free.t)
    conf = CONFIG.replace(segments=CONFIG.segments + 2)
    h = halfstep.half_step(jnp.asarray(theta0), jnp.asarray(omega0), jnp.asarray(0.0),
                           jnp.asarray(theta1), 0, TIED, (_train(m, t_kick),), conf)
    t_ref, om_ref, th_kick = _reference_half_step(theta0, omega0, 0.0, theta1, t_kick, m)
    # Both solutions agree to ~1e-10 on smooth steps (tolerances.py: the model's quadrature
    # against DOP853 at 1e-12; RK45 here at rtol 1e-12); 1e-9 is 10x that.
    assert abs(float(h.t) - t_ref) < 1e-9
    assert abs(float(h.omega) - om_ref) < 1e-9
    # Energy integral check: the jump adds exactly m at the kick angle.
    w2 = (math.sqrt(omega0 ** 2 + 2 * (math.cos(theta0) - math.cos(th_kick))) + m) ** 2
    assert abs(float(h.omega) - math.sqrt(w2 + 2 * (math.cos(th_kick) - math.cos(theta1)))) < 1e-9
    assert float(h.t) < float(free.t) and float(h.omega) > float(free.omega)
    # dy = v t summed over the impulse's two segments: one rounding, ~eps |v t| ~ 1e-16.
    assert abs(float(h.dy) - (-0.35) * float(h.t)) < 1e-12


def test_an_impulse_in_the_second_half_acts_on_the_new_stance_leg():
    """A kick after heel strike changes the second half only (and the device pays for it)."""
    env0 = walker.Environment(TIED)
    s0, o0 = walker.step(_state(), _controls(), jnp.asarray(0.0), True, env0, 0.0, CONFIG)
    t_kick = float(o0.t_end_of_stance) + 0.3
    conf = CONFIG.replace(segments=CONFIG.segments + 2)
    s1, o1 = walker.step(_state(), _controls(), jnp.asarray(0.0), True,
                         walker.Environment(TIED, (_train(0.03, t_kick),)), 0.0, conf)
    for f in ("t_end_of_stance", "end_omega", "work_pushoff", "work_heelstrike"):
        assert float(getattr(o1, f)) == float(getattr(o0, f))
    assert float(o1.t_midstance) < float(o0.t_midstance)
    # The energy integral conserves (w + m)^2 - w^2 and the speed falls toward mid-stance, so
    # the 0.03 kick raises it by at least 0.03; 0.02 is below that.
    assert float(s1[1]) > float(s0[1]) + 0.02


def test_resolve_counts_the_impulses_a_half_step_can_hold():
    p = replace_params(Params(), **{"exo_periodic.magnitude": 0.03, "exo_periodic.period": 3.5})
    conf = cfg.resolve(Config(devices=("exo_periodic",)), TIED, p)
    assert conf.segments == CONFIG.segments + int(C.MAX_HALF_STEP // 3.5) + 1
    assert registry.get("exo_periodic").group == "exo_periodic"


@pytest.mark.parametrize("name,value", [
    ("exo_periodic.magnitude", -0.01), ("exo_periodic.magnitude", 0.5),
    ("exo_periodic.period", 0.1), ("exo_periodic.phase", 1.5),
    ("exo_periodic.start_time", -1.0), ("exo_periodic.nominal_lead", -0.1),
])
def test_out_of_range_values_are_refused_naming_the_field(name, value):
    with pytest.raises(ValueError, match=name.replace(".", r"\.") + ".*allowed range"):
        validate_params(replace_params(Params(), **{name: value}))


def test_phase_gain_of_the_wrong_shape_is_refused():
    with pytest.raises(ValueError, match=r"exo_periodic\.phase_gain.*shape"):
        validate_params(replace_params(Params(), **{"exo_periodic.phase_gain": [0.5, 0.0, 1.0]}))


def test_impulse_phase_measure():
    """(t_imp - t_HS) / T_stride for the impulse within half a stride; NaN if none."""
    dev = PeriodicExoskeleton(magnitude=0.03, period=4.0, phase=0.25, start_time=10.0)  # 11, 15, ..
    ph = lambda t_hs, T: float(periodic.impulse_phase(dev, jnp.asarray(t_hs), jnp.asarray(T)))  # noqa: E731
    # Default rel 1e-6: a difference of small integers over 3.6 (one or two roundings).
    assert ph(14.0, 3.6) == pytest.approx(1.0 / 3.6)
    assert ph(16.0, 3.6) == pytest.approx(-1.0 / 3.6)
    assert ph(13.0, 4.0) == -0.5                           # [-0.5, 0.5): 11 in, 15 out
    assert math.isnan(ph(13.0, 2.0))                       # no impulse within half a stride
    assert math.isnan(ph(5.0, 3.6))                        # before the start
    assert math.isnan(float(periodic.impulse_phase(dev._replace(magnitude=0.0),
                                                   jnp.asarray(14.0), jnp.asarray(3.6))))


def test_phase_input_is_smooth_periodic_and_linear_near_zero():
    e = jnp.asarray([-0.5, -0.01, 0.0, 0.01, 0.5, 0.99])
    f = np.asarray(periodic.phase_input(e))
    # sin(pi) of a rounded pi is 1.2e-16; over 4 pi and times (1 + cos) <= 2: ~2e-17.
    assert f[2] == 0.0 and abs(f[0]) < 1e-15 and abs(f[4]) < 1e-15
    # f(e) = e (1 - (2 pi e)^2 / 2 + ...): 2e-3 relative at e = 0.01 is 3x the cubic term.
    assert f[3] == pytest.approx(0.01, rel=2e-3) and f[1] == pytest.approx(-0.01, rel=2e-3)
    # Default rel 1e-6: 2 pi 0.99 against -2 pi 0.01 (rounding ~1e-15 of a 0.06 sine).
    assert f[5] == pytest.approx(f[1])
    dev = PeriodicExoskeleton(magnitude=0.03, period=4.0, phase_gain=np.array([0.5, -0.2]),
                              nominal_lead=1.0)
    # Next impulse at 4.0 seen from t = 2.9: e = (4 - 2.9 - 1) / 4 = 0.025.
    u = np.asarray(periodic.feedback(dev, (), jnp.asarray(2.9), True))
    # Default rtol 1e-7: the same formula (e = 0.025 from a few roundings of 4 - 2.9 - 1).
    np.testing.assert_allclose(u, np.array([0.5, -0.2]) * float(periodic.phase_input(0.025)))
    assert not np.any(np.asarray(periodic.feedback(dev, (), jnp.asarray(2.9), False)))
    # Before the first impulse (at start_time + phase * period) the phase is not sensed.
    late = dev._replace(start_time=3.0)
    assert not np.any(np.asarray(periodic.feedback(late, (), jnp.asarray(2.9), True)))


# --- The phase in the learner's state, the lead in its controller (exo_periodic_learned) ---

_LEARNED_SET = {"exo_periodic.magnitude": 0.01, "exo_periodic.period": 3.53,
                "exo_periodic.phase_gain": [0.5, 0.0], "exo_periodic.start_time": 20.0,
                "exo_periodic.phase": 0.3}


def _learned_run(device, n=60, **extra):
    import jax
    from locad_jax.model import noise as nm
    from locad_jax.population.simulation import simulate
    params = replace_params(Params(), **{**_LEARNED_SET, **extra})
    z = nm.draw_many(jax.random.key(3), n, n_extra=1 if device == "exo_periodic_learned" else 0)
    return simulate(None, params, TIED, Config(n_strides=n, devices=(device,)), noise=z)


def test_learned_lead_device_without_its_phase_input_walks_as_the_fixed_lead_one():
    """With learning, memory and the phase gains off, the learned-lead device walks bitwise as
    ``exo_periodic`` (the same impulses and the release's draws: its exploration is a
    stream of its own), while the learner sees one more state and one more control."""
    off = {"learning_rate": 0.0, "memory_rate": 0.0, "memory_formation_rate": 0.0,
           "exo_periodic.phase_gain": [0.0, 0.0]}
    fixed, learned = _learned_run("exo_periodic", **off), _learned_run("exo_periodic_learned", **off)
    for name in ("t_end", "state", "impulse_phase", "J", "p_good", "p_try"):
        np.testing.assert_array_equal(np.asarray(learned.records[name]),
                                      np.asarray(fixed.records[name]), err_msg=name)
    st = learned.carry.states["least_squares"]
    assert st.g.shape == (9,) and st.window.rows.shape == (30, 2 * 5 + 9 + 1)
    assert fixed.carry.states["least_squares"].window.rows.shape == (30, 17)
    np.testing.assert_array_equal(np.asarray(learned.records["impulse_lead"]),
                                  PeriodicExoskeleton().nominal_lead / 3.53)
    assert np.all(np.isnan(np.asarray(fixed.records["impulse_lead"])))


def test_learned_lead_feedback_uses_the_lead_tried():
    dev = replace_params(Params(), **_LEARNED_SET, **{"exo_periodic.lead_unit": 2.0}).exo_periodic
    state = periodic.Lead(jnp.asarray(0.4), jnp.asarray(0.45))
    params = replace_params(Params(), **_LEARNED_SET, **{"exo_periodic.lead_unit": 2.0})
    from locad_jax.model.hooks import Feedback
    t = jnp.asarray(23.0)
    _, u = periodic.LEARNED.call("feedback", state, Feedback(t, True, None), params)
    np.testing.assert_array_equal(np.asarray(u), np.asarray(periodic.feedback(dev, (), t, True, 0.9)))
    assert np.any(np.asarray(u) != np.asarray(periodic.feedback(dev, (), t, True)))


def test_learner_state_holds_the_phase_and_its_controls_the_lead_tried():
    """The window's extra state column is the phase ``((t_next - t) / T) mod 1`` at each
    stride's mid-stance (0 before the first impulse); its extra control is the lead tried,
    ``nominal_lead / lead_unit`` plus exploration; the learner's steps move the nominal."""
    res = _learned_run("exo_periodic_learned", n=60, **{"exo_periodic.lead_unit": 10.0})
    rows = np.asarray(res.carry.states["least_squares"].window.rows)
    t = np.asarray(res.records["t_start"])
    dev = replace_params(Params(), **_LEARNED_SET, **{"exo_periodic.lead_unit": 10.0}).exo_periodic
    # rows hold strides 30..59 at i % 30
    want = np.asarray(periodic.phase(dev, jnp.asarray(t[30:])))
    # the same phase of the same times (t ~ 200, period 3.53): rounding of t_next - t, a
    # few eps x 200 / 3.53
    np.testing.assert_allclose(rows[np.arange(30, 60) % 30, 4], want, atol=1e-12)
    assert want.min() >= 0 and want.max() < 1 and not np.all(want == 0)
    assert float(periodic.phase(dev, jnp.asarray(1.0))) == 0.0   # before the first impulse
    c0 = PeriodicExoskeleton().nominal_lead / 10.0
    assert np.all(rows[:, 4 + 1 + 8] != c0)                       # explored (zero draws: no)
    lead = np.asarray(res.records["impulse_lead"])
    # c0 lead_unit / period: two roundings of a 0.28 value, ~6e-17; 1e-15 is loose.
    assert lead[29] == pytest.approx(c0 * 10.0 / 3.53, abs=1e-15)  # no step before a full window
    assert np.any(lead[31:] != lead[30])                          # the learner's steps move it


def test_the_extra_exploration_stream_leaves_the_release_draws_alone():
    import jax
    from locad_jax.model import noise as nm
    key = jax.random.key(7)
    a, b = nm.draw(key, 5), nm.draw(key, 5, n_extra=2)
    for x, y in zip(a[:5], b[:5]):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert a.extra is None and b.extra.shape == (2,)
    z = nm.draw_many(key, 10)
    with pytest.raises(ValueError, match="noise stream 'extra': missing"):
        nm.validate(z, 10, n_extra=1)
    with pytest.raises(ValueError, match="noise stream 'extra': given"):
        nm.validate(nm.draw_many(key, 10, n_extra=1), 10)


def test_learned_lead_window_must_exceed_the_fits_unknowns():
    """Its fits have 15 unknowns (an intercept, 5 states, 9 controls)."""
    Config(window=16, devices=("exo_periodic_learned",))
    with pytest.raises(ValueError, match="config window=15: must exceed the 15 unknowns"):
        Config(window=15, devices=("exo_periodic_learned",))


# --- Claims of Fig. 2d (slow) ---------------------------------------------------------------

WINDOW = 100   # last strides of the run
PER_SEED = 10  # initial phases spread over the cycle at each seed


@functools.lru_cache(maxsize=None)
def _runs(name):
    """{seed: run} of ``name``: PER_SEED participants per seed, one population."""
    exp = experiments.get(name)
    res, tables = seeds.run(exp, PER_SEED)
    period_s = exp.settings["exo_periodic.period"] * C.time_unit(exp.protocol.leg_length)
    phase0 = np.asarray(res.params.exo_periodic.phase)
    out = {}
    for j, (seed, df) in enumerate(tables.items()):
        sp = df.pivot(index="stride", columns="participant", values="stride_period").to_numpy()
        ph = df.pivot(index="stride", columns="participant", values="impulse_phase").to_numpy()
        out[seed] = dict(exp=exp, sp=sp, ph=ph, period_s=period_s, phase0=phase0,
                         fallen=np.zeros(sp.shape[1], bool))
    return out


def _period_error(run):
    """Per participant: |mean stride period over the last strides / impulse period - 1|."""
    return np.abs(np.nanmean(run["sp"][-WINDOW:], axis=0) / run["period_s"] - 1.0)


def _mean_phase(run):
    """Per participant: circular mean and concentration of the impulse phase, last strides."""
    z = np.nanmean(np.exp(2j * np.pi * run["ph"][-WINDOW:]), axis=0)
    return np.angle(z) / (2 * np.pi), np.abs(z)


def _natural_period_error(run):
    """Before the impulses (baseline), the stride period is off the impulse period by ~5%."""
    return np.abs(np.nanmedian(run["sp"][2:20]) / run["period_s"] - 1.0)


def _check_entrains(run):
    assert not run["fallen"].any()
    # Initial phases (of the three seeds' participants) spread over the cycle.
    # 30 uniform phases: P(range < 0.7) = 3e-4. Measured (16 participants, docs/beyond/
    # periodic-exo.md): natural period 4.4% / 3.8% off (bound 3%), then within 3.1e-4 of the
    # impulse period (0.5% each, 0.2% median), concentration >= 0.996 (0.9), |phase| <= 0.09
    # (0.15); 0.5% and 0.9 are the docs' criteria for entrained.
    assert np.ptp(run["phase0"]) > 0.7
    assert _natural_period_error(run) > 0.03
    err = _period_error(run)
    assert np.all(err < 0.005), err          # every participant: within 0.5% of the period
    assert np.median(err) < 0.002
    phase, conc = _mean_phase(run)
    assert np.all(conc > 0.9), conc          # phase locked
    assert np.all(np.abs(phase) < 0.15), phase  # near the heel strike (0)
    return phase


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
def test_faster_impulses_entrain_from_every_initial_phase(seed):
    phase = _check_entrains(_runs("periodic-exo-faster")[seed])
    assert np.median(phase) < 0.0    # locks with the impulse a little before heel strike


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
def test_slower_impulses_entrain_from_every_initial_phase(seed):
    phase = _check_entrains(_runs("periodic-exo-slower")[seed])
    assert np.median(phase) > 0.0    # ... and a little after it for slower impulses


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
def test_controller_only_entrains_faster_impulses(seed):
    _check_entrains(_runs("periodic-exo-faster-no-learning")[seed])


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
def test_controller_only_also_entrains_slower_impulses(seed):
    """Unlike the paper's remark on prior models (entrainment without learning only for
    higher frequencies), the controller with the phase input also entrains slower ones
    (docs/beyond/periodic-exo.md)."""
    _check_entrains(_runs("periodic-exo-slower-no-learning")[seed])


@functools.lru_cache(maxsize=None)
def _learned_lead_runs(name):
    """{seed: (impulse_phase, impulse_lead) (strides, participants)} of ``name``."""
    _, tables = seeds.run(experiments.get(name), seeds.PER_SEED)
    piv = lambda df, v: df.pivot(index="stride", columns="participant", values=v).to_numpy()  # noqa: E731
    return {seed: (piv(df, "impulse_phase"), piv(df, "impulse_lead")) for seed, df in tables.items()}


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="with the phase in the learner's state and the lead "
                   "in its controller (Methods) the learner's capped steps move the lead by "
                   "< 0.001 of a period over 2000 strides at the Methods' unit (lead_unit 1); "
                   "at larger units it wanders without converging (docs/beyond/periodic-exo.md)")
@pytest.mark.parametrize("name", ["periodic-exo-faster-learned-lead",
                                  "periodic-exo-slower-learned-lead"])
@pytest.mark.parametrize("seed", seeds.SEEDS)
def test_phase_converges_near_heel_strike_from_a_nominal_lead_off_it(name, seed):
    """Fig. 2d-iii: the impulse phase converges to heel strike, here from a controller whose
    nominal lead starts 0.2 of a period after it, the phase in the learner's state and the
    lead in the controller it tunes (Methods)."""
    ph, lead = _learned_lead_runs(name)[seed]
    assert np.all(np.isfinite(lead[-1]))
    z = np.nanmean(np.exp(2j * np.pi * ph[-WINDOW:]), axis=0)
    # The docs' criteria: concentration > 0.9 (entrained), within 0.1 of heel strike.
    assert np.all(np.abs(z) > 0.9)                              # locked ...
    assert np.all(np.abs(np.angle(z) / (2 * np.pi)) < 0.1)      # ... near heel strike

