"""Rival theories of split-belt adaptation (paper Figs. 8-9; docs/beyond/rival-theories.md).

Components: the belt-speed observer (eqs. 10-11, sensing path ``observer``)
and the kinematic task error (objective ``task_error``). Claims: one small
population per theory on a shortened classic split-belt protocol (the
classic protocol's speeds, 60 s tied baseline, the split held, then a short
tied post-adaptation; each theory applied as its config + settings).
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from locad_jax.workflows import experiments as ex
from locad_jax.model.components import observer
from locad_jax.workflows import protocols as pr
from locad_jax.workflows import runner
from locad_jax.model.components import task_error as te
from locad_jax.workflows import theories
from locad_jax.model import registry as lj_registry
from locad_jax.population import gait as lj_gait
from locad_jax.model.config import Config
from locad_jax.model.hooks import Observe
from locad_jax.model.params import Params, replace_params, validate_params
from locad_jax.workflows.table import columns

import seeds

RIVALS = ("symmetry-only", "task-error-a", "task-error-b", "proprioceptive-realignment-50",
          "proprioceptive-realignment-100")


# ---------------------------------------------------------------- validation, registry

def test_task_error_needs_the_observer():
    with pytest.raises(ValueError, match="sensing=.*'task_error' needs component 'observer'"):
        Config(objective="task_error")
    Config(objective="task_error", sensing="observer")


@pytest.mark.parametrize("name,value", [("observer.recalibration", 1.5),
                                        ("observer.common_rate", -0.1),
                                        ("observer.correction_rate", 2.0),
                                        ("task_error.weight_speed", -1.0)])
def test_bad_parameters_are_refused(name, value):
    with pytest.raises(ValueError, match=name.replace(".", r"\.")):
        validate_params(replace_params(Params(), **{name: value}))


def test_rival_experiments_are_theories_on_the_classic_protocol():
    classic = ex.get("classic-split-belt")
    for name in RIVALS:
        e = ex.get(name)
        th = theories.get({"symmetry-only": "symmetry"}.get(name, name))
        config, settings = th.config, th.settings
        assert e.protocol == classic.protocol and e.n_strides == classic.n_strides
        assert e.config == config and e.settings == settings
        Config(**config)
        validate_params(e.params())
    sym = ex.get("symmetry-only")
    assert sym.settings == ex.get("classic-split-belt-pure-symmetry").settings
    for name in ("proprioceptive-realignment-50", "proprioceptive-realignment-100"):
        e = ex.get(name)
        assert "proprio_correction" in e.records
        assert e.params().observer.recalibration == int(name.rsplit("-", 1)[1]) / 100
    for col in ("proprio_correction_1", "proprio_correction_2", "common_speed_estimate"):
        assert col in columns()


# ---------------------------------------------------------------- the observer

def _feed(b_odd, b_even, strides, g=observer.ObserverParams()):
    """Observer states after each stride fed sensed belt speeds b_odd, b_even."""
    def stride(state, _):
        for b in (b_odd, b_even):
            state, _ = observer.sense(state, jnp.asarray(b), jnp.asarray(0.0), g)
        return state, state

    return jax.lax.scan(stride, observer.init(None), None, length=strides)[1]


def test_observer_tied_belts_converges_to_the_common_speed_without_correction():
    st = _feed(0.35, 0.35, 300)
    # v_common starts at the first b = 0.35 and every update adds rate x 0: exact (1e-12
    # guards).
    np.testing.assert_allclose(st.v_common[-1], 0.35, atol=1e-12)
    np.testing.assert_allclose(st.correction, 0.0, atol=1e-12)


def test_observer_split_belts_fast_leg_positive_slow_leg_negative():
    g = observer.ObserverParams(common_rate=0.1, correction_rate=0.005)
    st = _feed(0.5, 0.25, 3000, g)
    # Steady alternation x' = 0.9 x + 0.1 b: v_common is 0.3684 after the slow step and the
    # corrections +-0.1316 (0.0066 off 0.375 and 0.125: exact arithmetic); 0.01 bounds it.
    # After 10 strides a correction has 1 - 0.995^10 = 5% of its end value (bound 10%).
    assert abs(st.v_common[-1] - 0.375) < 0.01           # the mean belt speed (after a slow step)
    d1, d2 = st.correction[-1]
    assert d1 > 0.1 and d2 < -0.1                        # the fast belt is belt 1
    assert abs(d1 - 0.125) < 0.01 and abs(d2 + 0.125) < 0.01
    # slow: the correction grows over hundreds of strides, not within a few
    assert st.correction[10, 0] < 0.1 * d1
    swapped = _feed(0.25, 0.5, 3000, g)
    assert swapped.correction[-1, 0] < -0.1 and swapped.correction[-1, 1] > 0.1


def test_observer_recalibrates_proprioception_only():
    st = observer.ObserverState(jnp.asarray(True), jnp.asarray(1, jnp.int32),
                                jnp.asarray(0.375), jnp.asarray([0.1, -0.12]))
    for r in (0.0, 0.5, 1.0):
        g = observer.ObserverParams(recalibration=r)
        _, omega_hat = observer.sense(st, jnp.asarray(0.3), jnp.asarray(0.01), g)
        # Default rel 1e-6 here and below: one or two roundings.
        assert float(omega_hat) == pytest.approx(0.3 + r * 0.12)     # leg 2's correction
    params = Params()._replace(observer=observer.ObserverParams(recalibration=1.0))
    s = jnp.asarray([0.0, 0.3, 0.0, 0.0, 0.35])
    _, obs = lj_registry.get("observer").call("observe", st, Observe(s, jnp.asarray(-0.29), 0.0,
                                                                     True, Config()), params)
    assert float(obs.v_lab) == pytest.approx(0.3 - 0.29)                # vision untouched


@pytest.mark.slow
def test_observer_without_recalibration_walks_as_the_release():
    """Sensing path ``observer`` at recalibration 0: the same steps, bitwise, over strides
    of a split (the learner then sees identical inputs)."""
    from locad_jax.model import schedule as sch
    from locad_jax.model import stride as strides
    from locad_jax.model.config import resolve
    from locad_jax.model.params import as_arrays

    schedule = sch.make_schedule([[0.0, -0.375, -0.375], [3.0, -0.375, -0.375],
                                  [6.0, -0.5, -0.25]])
    from locad_jax.model import constants as C

    params = as_arrays(Params(velocity_noise=0.01))
    p = jnp.asarray(C.DEFAULT_P) + 0.002 * jnp.arange(8) / 8
    z = jnp.asarray([0.3, -0.2])

    def run(name):
        cfg = resolve(Config(n_strides=1, sensing=name), schedule, params)
        c = strides.init_carry(schedule, cfg, params=params)

        def body(carry, _):
            s_, t, states = carry
            s_, outs, states, _ = strides.walk_stride(s_, p, t, params, z, schedule, cfg, states)
            return (s_, outs.t_midstance[1], states), (s_, outs.theta_end, outs.energy)

        return jax.jit(lambda c0: jax.lax.scan(body, c0, None, length=12))((c.s, c.t, c.states))

    _, base = run("velocity_noise")
    (_, _, states), obs = run("observer")
    ss = states["observer"]
    for a, b in zip(base, obs):
        np.testing.assert_array_equal(a, b)
    assert ss.correction[0] > 0 > ss.correction[1]        # the observer did run


# ---------------------------------------------------------------- the task error

def test_task_error_zero_at_tied_kinematics_and_weighted():
    v = 0.35
    ref = np.asarray(te.expected(v))
    # Interpolation at a node returns the table's value (at most one rounding).
    np.testing.assert_allclose(ref, te.TIED_KINEMATICS[4], rtol=1e-12)   # 0.35 is a node
    theta = np.arcsin(ref[1] / 2)
    outs = type("O", (), {"theta_end": jnp.asarray([theta, theta]),
                          "step_time": jnp.asarray([ref[2], ref[2]])})()
    mid = jnp.zeros((2, 5)).at[:, 1].set(ref[0])
    g = te.TaskErrorParams()
    # At the reference the errors are rounding (~1e-16), so their squares ~1e-32: abs 1e-20
    # is far above that, far below the 1%-level errors (~5e-2) checked next.
    assert float(te.error(outs, mid, v, g)) == pytest.approx(0.0, abs=1e-20)
    mid2 = mid.at[0, 1].set(1.1 * ref[0])                                # 10% speed error
    assert float(te.error(outs, mid2, v, g)) == pytest.approx(10 * 0.01 / 2)
    only_length = g._replace(weight_speed=0.0)
    assert float(te.error(outs, mid2, v, only_length)) == pytest.approx(0.0, abs=1e-20)
    # eq. 9's stance time: zero at the tied step time, off unless weighted
    stance = jnp.asarray([ref[2], 1.2 * ref[2]])                          # 20% on belt 2
    assert float(te.error(outs, mid, v, g, stance)) == pytest.approx(0.0, abs=1e-20)
    with_stance = g._replace(weight_stance_time=1.0)
    assert float(te.error(outs, mid, v, with_stance, stance)) == pytest.approx(10 * 0.04 / 2)
    assert float(te.error(outs, mid, v, with_stance, jnp.full(2, ref[2]))) == pytest.approx(
        0.0, abs=1e-20)


def test_state_error_zero_at_the_tied_state_and_weighted():
    """The Methods' E = s_hat_common - s_bar: zero on the recalled tied state, a weighted
    square of the absolute error otherwise; the lab-frame speed reads the stance belt."""
    v = 0.35
    ref = np.asarray(te.expected_state(v))                               # (2, 4)
    np.testing.assert_allclose(ref, te.TIED_STATES[4], rtol=1e-12)
    mid = jnp.zeros((2, 5)).at[:, 2].set(ref[:, 0]).at[:, 1].set(ref[:, 1]).at[:, 3].set(
        ref[:, 3])
    belts = jnp.asarray(ref[:, 2] - ref[:, 1])                           # = -v
    # The table's lab speed is omega + v_belt: -v up to rounding (~1e-16); 1e-6 is loose.
    np.testing.assert_allclose(belts, [-v, -v], atol=1e-6)
    g = te.StateErrorParams()
    # As above: squares of rounding-level errors (~1e-32).
    assert float(te.state_error(mid, belts, v, g)) == pytest.approx(0.0, abs=1e-20)
    off = mid.at[1, 3].add(0.2)                                          # running sum +0.2
    assert float(te.state_error(off, belts, v, g)) == pytest.approx(0.04 / 2)
    assert float(te.state_error(off, belts, v, g._replace(weight_integral=0.0))) == \
        pytest.approx(0.0, abs=1e-20)
    faster_belt = belts.at[0].add(-0.1)                                  # lab speed -0.1
    assert float(te.state_error(mid, faster_belt, v, g._replace(scale=3.0))) == \
        pytest.approx(3 * 0.01 / 2)


def test_tied_memory_is_monotone_in_speed():
    k = te.TIED_KINEMATICS
    assert np.all(np.diff(k[:, 0]) > 0) and np.all(np.diff(k[:, 1]) > 0)   # faster, longer
    assert np.all(np.diff(k[:, 2]) < 0)                                    # shorter steps


@pytest.mark.slow
def test_tied_memory_table_is_the_default_controllers_tied_walking():
    # The table regenerated by the same function from the same start (150 strides of a
    # contracting map, no learner): rounding only; 1e-9 is a loose bound.
    np.testing.assert_allclose(lj_gait.tied_kinematics(), te.TIED_KINEMATICS, rtol=1e-9, atol=1e-12)
    # the running sum settles to ~1e-9 in 400 strides
    np.testing.assert_allclose(lj_gait.tied_states(), te.TIED_STATES, rtol=1e-8, atol=1e-8)


def test_stance_time_of_tied_walking_is_the_step_time():
    """The stance-time term's reference: a leg's stance lasts one step in tied walking."""
    import locad_jax as lj

    quiet = Params(exploration=1e-9, learning_rate=0.0, memory_rate=0.0,
                   memory_formation_rate=0.0)
    res = lj.simulate(jax.random.key(0), quiet, lj.make_schedule([[0, -0.35, -0.35]]),
                      Config(n_strides=60, record=("stance_time", "step_time")))
    st, t = (np.asarray(res.records[k])[-1] for k in ("stance_time", "step_time"))
    assert np.all(np.isfinite(st)) and np.all(t > 1.0)
    # The steps differ by the default controller's odd/even asymmetry (~1e-7): measured
    # 1.3e-7 from the two steps' mean; 1e-6 is ~8x that.
    np.testing.assert_allclose(st, t.mean(), rtol=1e-6)


# ---------------------------------------------------------------- claims (slow)

SHORT = pr.Protocol([pr.Phase(60, pr.TIED, pr.TIED, "baseline"),
                     pr.Phase(1790, pr.FAST, pr.SLOW, "adaptation")])
#: Participants per seed and theory: two theories x three seeds x 2 fill a block of 16 rows.
PER_SEED = 2


@functools.lru_cache(maxsize=None)
def pair(first, second, n_strides):
    """Per-stride medians of two theories sharing a config, at each seed: ``{seed: {name:
    DataFrame indexed by stride}}``. PER_SEED participants of each seed per theory, all
    simulated as one block (the same participant keys for both theories: common random
    numbers) on the short protocol."""
    exps = [ex.get(n)._replace(protocol=SHORT) for n in (first, second)]
    assert Config(**exps[0].config) == Config(**exps[1].config)
    assert exps[0].records == exps[1].records
    keys = seeds.keys(PER_SEED)
    n = len(keys)
    pops = [e.population(keys) for e in exps]
    params = jax.tree_util.tree_map(
        lambda a, b: jnp.concatenate([jnp.broadcast_to(a, (n,) + jnp.shape(a)),
                                      jnp.broadcast_to(b, (n,) + jnp.shape(b))]),
        pops[0][0], pops[1][0])
    record = runner.TABLE_RECORDS + tuple(exps[0].records)
    r = runner.run_population(jnp.concatenate([keys, keys]), params, pops[0][1], n_strides,
                              record, config=exps[0].config)
    assert not r.fallen.any(), (first, second)
    df = r.table(SHORT)
    out = {s: {} for s in seeds.SEEDS}
    for j, name in enumerate((first, second)):
        for seed, part in seeds.label(df, PER_SEED, offset=j * n).items():
            out[seed][name] = part.groupby("stride").median(numeric_only=True)
    return out


def split_stride(m):
    """First stride on split belts."""
    return int(np.argmax(np.abs(m.v_belt1.to_numpy() - m.v_belt2.to_numpy()) > 0.2))


def window(m, col, a, b):
    """Median of the population median over strides a .. b - 1 after the split."""
    k = split_stride(m)
    return float(np.median(m[col].to_numpy()[k + a:k + b]))


N_LEARN = 1100      # 55 tied strides, then ~1045 on split belts
N_REALIGN = 700     # 55 tied, ~645 split: the corrections' time constant is 200 strides


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
def test_symmetry_only_reaches_symmetry_unlike_energy(seed):
    runs = pair("classic-split-belt", "symmetry-only", N_LEARN)[seed]
    sym, energy = runs["symmetry-only"], runs["classic-split-belt"]
    # Measured (16 participants, full protocol, docs/beyond/rival-theories.md): transient
    # -0.157, symmetry-only's end 0.000; the bounds are ~3/4 of the transient and 0.01 and
    # 0.02 either side of symmetry.
    assert window(sym, "step_length_asymmetry", 0, 10) < -0.12          # the split's transient
    assert abs(window(sym, "step_length_asymmetry", 945, 1045)) < 0.01   # perfect symmetry
    assert window(energy, "step_length_asymmetry", 945, 1045) > 0.02     # energy: positive


def energy_windows(m, end, width=50):
    """Medians of the energy rate over consecutive windows after the split's first 10
    strides, up to ``end`` strides after the split."""
    return np.asarray([window(m, "energy_rate", a, a + width) for a in range(10, end - width + 1,
                                                                              width)])


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
def test_task_error_a_positive_asymmetry_with_non_monotonic_energy(seed):
    m = pair("task-error-a", "task-error-b", N_LEARN)[seed]["task-error-a"]
    assert window(m, "step_length_asymmetry", 0, 10) < -0.12
    # Measured (docs): a ends +0.200, energy falls 0.215 -> 0.117 then rises to 0.181;
    # b ends +0.002, energy falls 0.216 -> 0.109 monotonically. Bounds 1/3 to 1/13 of each.
    assert window(m, "step_length_asymmetry", 945, 1045) > 0.03          # positive, as in experiment
    e = energy_windows(m, 1045)
    assert e.min() < e[0] - 0.03                                        # energy first falls ...
    assert e[-1] > e.min() + 0.005                                      # ... then rises again


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
def test_task_error_b_reaches_symmetry_with_falling_energy(seed):
    # The paper's other weighting stops at substantially negative asymmetry; this one
    # (step length and step time) does not: it reaches symmetry (docs/beyond/rival-theories.md).
    m = pair("task-error-a", "task-error-b", N_LEARN)[seed]["task-error-b"]
    assert window(m, "step_length_asymmetry", 0, 10) < -0.12
    assert abs(window(m, "step_length_asymmetry", 945, 1045)) < 0.01
    e = energy_windows(m, 1045)
    assert e[-1] < e[0] - 0.03                                          # energy falls ...
    assert e[-1] < e.min() + 0.002                                      # ... and does not rise again


@functools.lru_cache(maxsize=None)
def single(name, n_strides):
    """Per-stride medians of one theory at each seed (seeds.PER_SEED participants each) on
    the short protocol: ``{seed: DataFrame indexed by stride}``."""
    e = ex.get(name)._replace(protocol=SHORT)
    _, tables = seeds.run(e, n_strides=n_strides)
    return {seed: df.groupby("stride").median(numeric_only=True) for seed, df in tables.items()}


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
def test_methods_task_error_settles_short_of_symmetry_with_falling_energy(seed):
    """The Methods' task error (E = s_hat_common - s_bar on the mid-stance state, equal
    weights): the paper's second weighting, "monotonic energy decrease ... a steady state
    with substantial negative step length asymmetry" (docs/beyond/rival-theories.md). The
    energy falls by ~0.05 and then creeps up by up to ~0.002 late in the split at some
    seeds: asserted as a fall that ends within 10% of its size above its minimum."""
    m = single("task-error-state", N_LEARN)[seed]
    # Measured transient -0.157 (docs), as in the tests above.
    assert window(m, "step_length_asymmetry", 0, 10) < -0.12
    end = window(m, "step_length_asymmetry", 945, 1045)
    # Measured (docs): task-error-state ends at -0.034 with energy -0.045; bounds below it.
    assert end < -0.02                                                  # negative ...
    assert abs(window(m, "step_length_asymmetry", 845, 945) - end) < 0.01   # ... and settled
    e = energy_windows(m, 1045)
    assert e[-1] < e[0] - 0.03                                          # energy falls ...
    assert e[-1] < e.min() + 0.1 * (e[0] - e.min())                     # ... nearly monotonically


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
def test_proprioceptive_realignment(seed):
    runs = pair("proprioceptive-realignment-50", "proprioceptive-realignment-100", N_REALIGN)[seed]
    end = {}
    for name, m in runs.items():
        on_tied = (m.v_belt1 == m.v_belt2).to_numpy()
        tied = m[["proprio_correction_1", "proprio_correction_2"]].to_numpy()[on_tied]
        # On tied belts b = omega - v_lab = -v_belt to rounding: the corrections stay ~1e-17
        # (here 0 in docs); 1e-9 is loose.
        assert np.abs(tied).max() < 1e-9                                # none on tied belts
        c1 = window(m, "proprio_correction_1", 545, 645)
        c2 = window(m, "proprio_correction_2", 545, 645)
        # Measured (docs, full split): corrections +-0.1315 (time constant 200 strides), the
        # asymmetry from -0.156 to -0.106 (50%) and -0.050 (100%), energy 0.214 -> 0.159 / 0.153;
        # the bounds are below each change (after 10 strides a correction has ~5%: bound 20%).
        assert c1 > 0.1 and c2 < -0.1                                   # fast leg +, slow leg -
        assert window(m, "proprio_correction_1", 0, 10) < 0.2 * c1      # it grows slowly
        first = window(m, "step_length_asymmetry", 0, 10)
        end[name] = window(m, "step_length_asymmetry", 545, 645)
        assert first < -0.12
        assert first + 0.03 < end[name] < -0.02                         # reduced, still negative
        assert window(m, "energy_rate", 545, 645) < window(m, "energy_rate", 0, 10) - 0.005
    assert end["proprioceptive-realignment-100"] > end["proprioceptive-realignment-50"] + 0.01


# ---------------------------------------------------------------- a walk no person takes

def test_implausible_gait_flags_asymmetry_or_energy_far_outside_walking():
    import pandas as pd

    from locad_jax.workflows.summary import implausible_gait

    n = 200
    base = dict(stride=np.arange(n), fallen=False)
    rows = [pd.DataFrame({**base, "participant": 0, "step_length_asymmetry": 0.02,
                          "energy_rate": 0.07}),
            pd.DataFrame({**base, "participant": 1, "energy_rate": 0.07,
                          "step_length_asymmetry": np.where(np.arange(n) > 120, 0.9, 0.0)}),
            pd.DataFrame({**base, "participant": 2, "step_length_asymmetry": 0.0,
                          "energy_rate": np.where(np.arange(n) > 120, 0.5, 0.07)})]
    assert implausible_gait(pd.concat(rows)).tolist() == [False, True, True]


def test_implausible_gait_of_a_run_s_table_is_that_of_its_rows_in_any_order():
    """A run's table is read as (participants, strides) arrays; any other by groups."""
    import pandas as pd

    from locad_jax.workflows.summary import implausible_gait

    rng = np.random.default_rng(0)
    n, P = 120, 8
    fall = np.array([n, n, 30, 0, 70, n, 10, n])            # first fallen stride (n: none)
    asym = rng.normal(0.0, 0.4, (P, n)) + np.linspace(0, 1, P)[:, None] * (np.arange(n) > 60)
    energy = 0.07 * np.exp(rng.normal(0, 0.2, (P, n))) * np.where(
        np.arange(P)[:, None] % 3 == 1, 1 + 10 * (np.arange(n) > 60), 1)
    # 26 of the last 50 walking strides far from symmetry (before a fall at 70, and at the
    # end): flagged only by the window that ends at the last walking stride
    asym[4], asym[7] = 0.0, 0.0
    asym[4, 70 - 26:70], asym[7, n - 26:] = 0.9, 0.9
    fallen = np.arange(n) >= fall[:, None]
    df = pd.DataFrame({"participant": np.repeat(np.arange(P) + 5, n),
                       "stride": np.tile(np.arange(n), P), "fallen": fallen.ravel(),
                       "step_length_asymmetry": np.where(fallen, np.nan, asym).ravel(),
                       "energy_rate": np.where(fallen, np.nan, energy).ravel()})
    run = implausible_gait(df)
    rows = implausible_gait(df.sample(frac=1.0, random_state=1))
    pd.testing.assert_series_equal(run, rows)
    assert run.index.tolist() == [5, 6, 7, 9, 10, 11, 12] and 0 < run.sum() < len(run)
    assert run[9] and run[12]


@pytest.mark.slow
def test_task_error_a_drift_after_the_split_is_flagged():
    """Task error a, after the split on tied belts, drifts to an asymmetry near 1 and an
    energy rate ~30 times baseline: the run says so (issue: never a silent curve)."""
    from locad_jax.workflows import summary

    e = ex.get("task-error-a")
    r = runner.run(e, 2, 0)
    df = r.table(e.protocol)
    assert summary.implausible_gait(df).all()
    assert any("outside human gait" in w for w in summary.run_warnings(e, r, e.n_strides, df))
    last = df[df.participant == 0].tail(50)
    # Measured (docs, 2 participants): median asymmetry 0.956, energy rate 27 x baseline.
    assert last.step_length_asymmetry.median() > 0.9
