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
    assert abs(float(h.t) - t_ref) < 1e-9
    assert abs(float(h.omega) - om_ref) < 1e-9
    # Energy integral check: the jump adds exactly m at the kick angle.
    w2 = (math.sqrt(omega0 ** 2 + 2 * (math.cos(theta0) - math.cos(th_kick))) + m) ** 2
    assert abs(float(h.omega) - math.sqrt(w2 + 2 * (math.cos(th_kick) - math.cos(theta1)))) < 1e-9
    assert float(h.t) < float(free.t) and float(h.omega) > float(free.omega)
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
    assert f[2] == 0.0 and abs(f[0]) < 1e-15 and abs(f[4]) < 1e-15
    assert f[3] == pytest.approx(0.01, rel=2e-3) and f[1] == pytest.approx(-0.01, rel=2e-3)
    assert f[5] == pytest.approx(f[1])
    dev = PeriodicExoskeleton(magnitude=0.03, period=4.0, phase_gain=np.array([0.5, -0.2]),
                              nominal_lead=1.0)
    # Next impulse at 4.0 seen from t = 2.9: e = (4 - 2.9 - 1) / 4 = 0.025.
    u = np.asarray(periodic.feedback(dev, (), jnp.asarray(2.9), True))
    np.testing.assert_allclose(u, np.array([0.5, -0.2]) * float(periodic.phase_input(0.025)))
    assert not np.any(np.asarray(periodic.feedback(dev, (), jnp.asarray(2.9), False)))
    # Before the first impulse (at start_time + phase * period) the phase is not sensed.
    late = dev._replace(start_time=3.0)
    assert not np.any(np.asarray(periodic.feedback(late, (), jnp.asarray(2.9), True)))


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


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="the phase locks where the controller's nominal lead "
                   "puts it, with or without learning: the learner has neither the phase in "
                   "its state nor the lead in its controller (docs/beyond/periodic-exo.md)")
@pytest.mark.parametrize("seed", seeds.SEEDS)
def test_phase_converges_near_heel_strike_from_a_nominal_lead_off_it(seed):
    """Fig. 2d-iii: the impulse phase converges to heel strike, here from a controller whose
    nominal lead puts the impulse 0.2 of a period after it (with learning)."""
    exp = experiments.get("periodic-exo-faster")
    lead = exp.settings.get("exo_periodic.nominal_lead", PeriodicExoskeleton().nominal_lead)
    shifted = exp._replace(settings={**exp.settings, "exo_periodic.nominal_lead":
                                     lead + 0.2 * exp.settings["exo_periodic.period"]})
    df = seeds.run(shifted)[1][seed]
    ph = df.pivot(index="stride", columns="participant", values="impulse_phase").to_numpy()
    z = np.nanmean(np.exp(2j * np.pi * ph[-WINDOW:]), axis=0)
    assert np.all(np.abs(z) > 0.9)                              # locked ...
    assert np.all(np.abs(np.angle(z) / (2 * np.pi)) < 0.1)      # ... near heel strike
