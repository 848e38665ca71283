"""The core's components: numerics derived at the boundary, devices, objectives,
the parameter tree, the delay device, the light import."""

import doctest
import importlib
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import locad_jax as lj
from locad_jax.model import constants as C
from locad_jax.model.components import devices
from locad_jax.model import halfstep
from locad_jax.model import stride as strides
from locad_jax.model.components.devices import delayed
from locad_jax.model import config as config_mod
from locad_jax.model.component import Start
from locad_jax.model.hooks import ContextValue, Stance
from locad_jax.model.params import as_arrays

TIED = lj.make_schedule([[0, -0.35, -0.35]])
KEY = jax.random.key(0)
QUIET = lj.Params(exploration=0.0, energy_noise_mult=0.0)   # deterministic strides


# --- numerics derived and checked at the boundary ----------------------------

def test_exoskeleton_acts_when_selected_and_is_never_switched_on_silently():
    exo = lj.Params(exo=lj.Exoskeleton(magnitude=0.2))
    with_exo = lj.simulate(KEY, exo, TIED, lj.Config(n_strides=2, devices=("exo",)))
    without = lj.simulate(KEY, lj.Params(), TIED, lj.Config(n_strides=2))
    t_with = np.asarray(with_exo.records["step_time"])
    t_without = np.asarray(without.records["step_time"])
    # Here: step times 1.67-1.71 with the device, 1.84-1.85 without (a 0.13-0.17 effect);
    # each bound lies ~0.01 outside its group, far above rounding.
    assert np.all(t_with < 1.72) and np.all(t_without > 1.83)   # assistance shortens steps
    with pytest.raises(ValueError, match=r"params exo: set .*'exo'.*devices=\(\)"):
        lj.simulate(KEY, exo, TIED, lj.Config(n_strides=2))


def test_config_that_cannot_represent_the_inputs_is_rejected():
    dense = lj.make_schedule([[0.0, -0.35, -0.35], [0.5, -0.36, -0.35], [1.0, -0.35, -0.35],
                              [1.5, -0.36, -0.35], [2.0, -0.35, -0.35]])
    need = lj.resolve(lj.Config(), dense, lj.Params()).segments
    assert need == 1 + int(4.0 // 0.5) + 1
    with pytest.raises(ValueError, match="segments=2.*need 10"):
        lj.simulate(KEY, lj.Params(), dense, lj.Config(n_strides=2, segments=2))
    with pytest.raises(ValueError, match="devices"):
        lj.Config(devices=("nonsense",))
    with pytest.raises(ValueError, match="objective"):
        lj.Config(objective="nonsense")


def test_noisy_belt_schedules_get_the_segments_they_need():
    from locad_jax.workflows import experiments as ex
    e = ex.get("abrupt-noisy")
    keys = lj.participant_keys(0, 2)
    params, schedule = e.population(keys)
    cfg = lj.resolve(lj.Config(), schedule, params)
    assert cfg.segments >= 3 and cfg.devices == ()


# --- devices -------------------------------------------------------------------

def test_delayed_exoskeleton_is_the_exoskeleton_at_the_phase_matched_angle():
    dev = lj.DelayedExoskeleton(magnitude=0.2, half_width=0.1, start_angle=0.1)
    exo = devices.exoskeleton.triangle(lj.Exoskeleton(magnitude=0.2, half_width=0.1,
                                                      start_angle=0.1))
    prev, now = jnp.asarray(0.30), jnp.asarray(0.33)
    f = delayed.stance(dev, prev, now)
    theta = jnp.linspace(-0.4, 0.4, 81)
    # r = (theta - q s)/(w s) against (theta/s - q)/w: a few roundings of r (<= 2 where the
    # torque is not 0), times a = 0.2: ~4e-16; 1e-15 is 2.5x that.
    np.testing.assert_allclose(f.torque(theta), exo.torque(theta * prev / now), atol=1e-15)
    # Potential is the antiderivative of the torque (trapezoid check).
    grid = jnp.linspace(0.0, 0.4, 4001)
    cum = jnp.concatenate([jnp.zeros(1), jnp.cumsum(0.5 * (f.torque(grid[1:]) + f.torque(grid[:-1]))
                                                    * jnp.diff(grid))])
    # Trapezoid, h = 1e-4, exact on linear pieces: error only in the 3 cells holding a kink,
    # <= h^2 |slope jump| / 8 each (jumps 1.8, 3.6, 1.8): <= 9e-9 in all; 1e-7 is 11x.
    np.testing.assert_allclose(f.potential(grid) - f.potential(grid[0]), cum, atol=1e-7)
    same = delayed.stance(dev, now, now)
    np.testing.assert_array_equal(same.torque(theta), exo.torque(theta))


def test_delay_device_runs_as_a_registered_device():
    on = 0.0
    exo = QUIET._replace(exo=lj.Exoskeleton(magnitude=0.2, start_time=on))
    dly = QUIET._replace(exo_delayed=lj.DelayedExoskeleton(magnitude=0.2, start_time=on))
    cfg = lj.Config(n_strides=12)
    a = lj.simulate(KEY, exo, TIED, cfg.replace(devices=("exo",)))
    b = lj.simulate(KEY, dly, TIED, cfg.replace(devices=("exo_delayed",)))
    # The first step starts at the nominal gait (theta_e = the device's initial
    # memory), so it is identical; once the step length changes, the delay shows.
    assert float(a.records["step_time"][0, 0]) == float(b.records["step_time"][0, 0])
    diff = np.abs(np.asarray(a.records["theta_end"]) - np.asarray(b.records["theta_end"]))
    # Measured effect 3.9e-4 rad; 1e-5 is 40x below it and far above rounding.
    assert diff[1:].max() > 1e-5
    # Its state is the last step's end-of-stance angle.
    # Default rtol 1e-7: the same number stored in the state and in the record (exact).
    np.testing.assert_allclose(float(b.carry.states["exo_delayed"]),
                               float(b.records["theta_end"][-1, 1]))
    assert not bool(b.fallen)


def test_registered_devices_follow_the_protocol():
    params = lj.Params()
    cfg = lj.resolve(lj.Config(), TIED, params)
    start = Start(TIED, jnp.asarray(0.0), jnp.asarray(C.DEFAULT_P),
                  ContextValue(jnp.zeros(2), jnp.zeros(2)), cfg)
    assert {d.name for d in lj.registry.components("device")} >= {
        "exo", "exo_delayed", "exo_periodic", "exo_freq"}
    for d in lj.registry.components("device"):
        group = getattr(params, d.group)
        assert d.group in params._fields and lj.registry.get(d.name) is d
        assert not config_mod.asks_for(d, group)       # defaults never ask for a device
        st = d.init(params, start)
        st2, force = d.call("stance", st, Stance(jnp.asarray(0.33), jnp.asarray(0.0), True, cfg),
                            params)
        assert jax.tree_util.tree_structure(st2) == jax.tree_util.tree_structure(st)
        for method in ("torque", "potential", "kinks", "next_impulse"):
            assert callable(getattr(force, method))
        assert np.shape(force.switch_on) == ()
        assert d.events is not None and d.events(group) >= 1


# --- objectives and the parameter tree ------------------------------------------

def test_objective_registry_matches_the_weighting():
    cfg = lj.Config(n_strides=6)
    for name, lam in (("energy", 1.0), ("symmetry", 0.0)):
        a = lj.simulate(KEY, lj.Params(lambda_energy=lam), TIED, cfg)
        b = lj.simulate(KEY, lj.Params(), TIED, cfg.replace(objective=name))
        # lambda 1 or 0 reduces the weighted sum to one term exactly (x 1 + 0); 6 strides are
        # inside the learner's first window (no fit, no amplification): equal bits (measured),
        # 1e-13 ~ 500 eps.
        np.testing.assert_allclose(a.records["J"], b.records["J"], rtol=1e-13, atol=1e-16)


def test_parameter_tree_names_shapes_and_ranges():
    specs = lj.specs()
    assert {"learning_rate", "gains", "exo.magnitude", "exo_delayed.start_time"} <= set(specs)
    assert specs["gains"].spec.shape == (2, 4)
    assert specs["memory_rate"].spec.hi == 1.0 and specs["learning_rate"].spec.unit
    assert all(leaf.spec.doc for leaf in specs.values())
    p = lj.replace_params(lj.Params(), **{"exo.magnitude": 0.3, "learning_rate": 2e-4})
    assert p.exo.magnitude == 0.3 and p.learning_rate == 2e-4
    with pytest.raises(ValueError, match="'gains': expected shape"):
        lj.simulate(KEY, lj.Params(gains=np.ones(4)), TIED, lj.Config(n_strides=2))
    with pytest.raises(ValueError, match=r"exo_delayed\.half_width"):
        lj.simulate(KEY, lj.Params(exo_delayed=lj.DelayedExoskeleton(half_width=0.0)), TIED,
                    lj.Config(n_strides=2))


def test_parameters_survive_pickling_and_copying():
    """A run's result (its Params) goes through pickle (Dask, multiprocessing) and copy."""
    import copy
    import pickle

    p = lj.replace_params(lj.Params(), **{"exo.magnitude": 0.3, "learning_rate": 2e-4})
    for q in (pickle.loads(pickle.dumps(p)), copy.deepcopy(p), copy.copy(p)):
        assert q._fields == p._fields and q.exo.magnitude == 0.3 and q.learning_rate == 2e-4
        for a, b in zip(jax.tree_util.tree_leaves(q), jax.tree_util.tree_leaves(p)):
            np.testing.assert_array_equal(a, b)
    with pytest.raises(AttributeError, match="no field 'nope'"):
        pickle.loads(pickle.dumps(p)).nope


def test_gains_are_a_parameter():
    cfg = lj.Config(n_strides=4)
    a = lj.simulate(KEY, lj.Params(gain_scaling=0.5), TIED, cfg)
    b = lj.simulate(KEY, lj.Params(gains=0.5 * C.GAINS), TIED, cfg)
    np.testing.assert_array_equal(a.records["theta_end"], b.records["theta_end"])
    keys = lj.participant_keys(0, 2)
    pop = lj.simulate_population(keys, lj.Params(gains=np.stack([C.GAINS, 0.5 * C.GAINS])),
                                 TIED, cfg)
    one = lj.simulate(keys[1], lj.Params(gains=0.5 * C.GAINS), TIED, cfg)
    # A row of a batch of 2 against a single run, 4 strides (no learner fit yet): rounding
    # of the walker only (equal bits measured); 1e-12 ~ 5e3 eps is a loose bound.
    np.testing.assert_allclose(pop.records["theta_end"][1], one.records["theta_end"], rtol=1e-12)


def test_component_states_in_the_carry():
    cfg = lj.resolve(lj.Config(n_strides=3), TIED, lj.Params())
    c = strides.init_carry(TIED, cfg)
    learner = c.states["least_squares"]
    assert learner.window.x().shape == (30, 4) and learner.window.p().shape == (30, 8)
    assert c.states["linear"].M.shape == (8, 2) and c.states["velocity_noise"] == ()
    assert set(c.states) == set(cfg.selected)
    res = lj.simulate(KEY, lj.Params(), TIED, lj.Config(n_strides=3))
    np.testing.assert_array_equal(res.carry.states["least_squares"].window.J[:3], res.records["J"])


# --- the light import and the docstring example --------------------------------

def test_import_locad_jax_leaves_out_pandas_matplotlib_tqdm():
    code = ("import sys, locad_jax; bad = [m for m in ('pandas', 'matplotlib', 'tqdm') "
            "if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def test_simulate_docstring_example_runs():
    module = importlib.import_module("locad_jax.population.simulation")
    res = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert res.attempted >= 1 and res.failed == 0


def test_walk_from_the_components_states_equals_walk():
    cfg = lj.resolve(lj.Config(), TIED, lj.Params())
    pa = as_arrays(lj.Params())
    s, p = jnp.asarray(C.INITIAL_STATE), jnp.asarray(C.DEFAULT_P)
    s1, o1 = strides.walk(s, p, jnp.asarray(0.0), pa, jnp.zeros(2), TIED, cfg)
    fresh = strides.init_carry(TIED, cfg, params=pa)
    s2, o2, _, _ = strides.walk_stride(s, p, jnp.asarray(0.0), pa, jnp.zeros(2), TIED, cfg,
                                       fresh.states)
    np.testing.assert_array_equal(s1, s2)
    np.testing.assert_array_equal(o1.step_time, o2.step_time)


def test_analysis_and_sweeps_install_inside_the_package(tmp_path):
    """No generic top-level ``analysis`` module: it is ``locad_jax.analysis``."""
    code = ("import importlib.util as u, locad_jax.analysis.stats, locad_jax.sweeps as s; "
            "assert u.find_spec('analysis') is None; "
            "assert 'learning-rate' in s.names() and s.path('learning-rate').endswith('.toml')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=tmp_path)
    assert out.returncode == 0, out.stderr


# --- the half step's interpolant ----------------------------------------------

@pytest.mark.parametrize("n", [4, 12, 16])
def test_half_step_interpolant_is_the_legendre_series_through_the_nodes(n):
    """The power-series coefficients (Horner's rule) of the interpolant of the
    integrand and of its antiderivative from -1 equal numpy's Legendre fit
    through the Gauss nodes and its integral."""
    x, _ = np.polynomial.legendre.leggauss(n)
    f = 1.0 / np.sqrt(1.2 + 0.5 * np.cos(x) - 0.3 * x)
    rate, anti = halfstep._interpolant_matrices(n)
    leg = np.polynomial.legendre.legfit(x, f, n - 1)
    u = np.linspace(-1.0, 1.0, 9)

    def atol(matrix):
        # Rounding bound of the power series on [-1, 1] (Higham, Accuracy and Stability,
        # 3.1 and 5.1): each coefficient is an inner product of n terms (error <= gamma_n
        # = n eps times sum_i |f_i| |matrix_ij|) and Horner's rule over n coefficients adds
        # gamma_2n times sum_j |c_j| |u|^j, so together at most 3 n eps times the sum of
        # |f_i| |matrix_ij| over i and j (|u| <= 1); the Legendre reference (a
        # least-squares fit, Clenshaw) is far more accurate. (n eps alone is exceeded by
        # 1% on some x86-64 CPUs.)
        return 3 * n * np.finfo(float).eps * float((np.abs(f) @ np.abs(matrix)).sum())

    np.testing.assert_allclose(np.polynomial.polynomial.polyval(u, f @ rate),
                               np.polynomial.legendre.legval(u, leg), rtol=0, atol=atol(rate))
    np.testing.assert_allclose(np.polynomial.polynomial.polyval(u, f @ anti),
                               np.polynomial.legendre.legval(u, np.polynomial.legendre.legint(leg, lbnd=-1)),
                               rtol=0, atol=atol(anti))
