"""Foot mass (paper Fig. 2b): the swing component, its parameters, context and claims.

Conventions: the foot-mass experiments load foot 1, which swings and lands in
even steps, so on their tied belts ``step_length_asymmetry`` is
``(D_loaded - D_unloaded) / (D_loaded + D_unloaded)`` (see docs/beyond/foot-mass.md).
"""

import functools
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import locad_jax as lj
from locad_jax.model.hooks import Sense
from locad_jax import cli
from locad_jax.model import controller
from locad_jax.workflows import experiments
from locad_jax.workflows import measures
from locad_jax.model import constants as C
from locad_jax.workflows import protocols as pr
from locad_jax.model import schedule as sch
from locad_jax.model.components import swing
from locad_jax.model import walker
from locad_jax.model.params import as_arrays, replace_params, validate_params
from locad_jax.tools import tolerances as tol

import seeds

DATA = os.path.join(os.path.dirname(__file__), "data")
TIED = pr.Protocol([pr.Phase(120, -0.35, -0.35, "tied")]).schedule()


# --- equal default masses: the release's walker, bitwise ---------------------

def test_step_at_default_masses_is_the_release_walker_bitwise():
    """A step through the swing component (foot masses of the default body, traced) equals
    the release's plant step (the controller's angle is the step's, swing cost with
    C.FOOT_MASS), for controls and a state off nominal."""
    cfg = lj.resolve(lj.Config(), TIED, lj.Params())
    pa = as_arrays(lj.Params())
    s = jnp.asarray(C.INITIAL_STATE) + jnp.asarray([0.0, 0.01, 0.02, 0.0, 0.0])
    u = controller.Controls(jnp.asarray(0.35), jnp.asarray(0.16))

    def both(s, u, pa, odd):
        m = swing.step_masses(swing.foot_masses(pa.body, jnp.asarray(0.0)), odd)
        landed, _ = swing.land(swing.init(C.DEFAULT_P), u, m[0])
        new = walker.step(s, landed, jnp.asarray(0.0), odd, walker.Environment(TIED, (), m),
                          jnp.asarray(0.0), cfg)
        release = walker.step(s, u, jnp.asarray(0.0), odd, walker.Environment(TIED, ()),
                              jnp.asarray(0.0), cfg)
        return new, release

    (x1, o1), (x2, o2) = jax.jit(both, static_argnums=3)(s, u, pa, True)   # even: the run below
    np.testing.assert_array_equal(x1, x2)
    for f in walker.StepOut._fields:
        np.testing.assert_array_equal(getattr(o1, f), getattr(o2, f), err_msg=f)


def test_learning_run_at_defaults_equals_the_release():
    """A short learning run (tied then split belts, memory and learner on) with the
    foot-mass group at its defaults set explicitly equals, bitwise, the run without
    it, and equals the release's code (data written by
    tests/data/make_foot_mass_release.py from the commit before this component) within
    twice the golden tolerances (each is within them of the release): bitwise until the
    half step's event location was evaluated by Horner's rule (the last bits of the half
    steps that hold a belt knot); since 0.4.0 the sines and cosines are the package's own,
    the learner's fit is its slid inverse (docs/MODEL.md) and XLA compiles the stride
    loop as one kernel, which move the fits more."""
    make = _release_run()
    ref = np.load(os.path.join(DATA, "foot_mass_release.npz"))
    params = replace_params(lj.Params(), **cli.parse_sets(["body.foot_mass=0.05,0.05",
                                                           "body.added_mass=0,0"]))
    got, plain = make.run(params), make.run(lj.Params())
    # A learning run: the walker walks all 40 strides and the learner fits from stride 14.
    assert np.isfinite(got["state"]).all()
    assert (np.abs(got["grad"]).sum(axis=-1) > 0).sum() >= 20
    for k in make.FIELDS:
        np.testing.assert_array_equal(got[k], plain[k], err_msg=k)
        # Against data stored from earlier numerics: last-bit differences (~1e-13 relative
        # in a step) pass through the learner's fits, which in this run are barely
        # determined (a window of 14 rows for 13 unknowns): the gradients differ by up to
        # 1e-3 relative (two programs that differ only in last bits: 7e-6 and 4e-4 at
        # stride 24), the controller by the learning step times that, and the positions on
        # the belt (state 3 and 4) and the times integrate it over the strides that follow.
        # That is the golden learning runs' situation, so their tolerances, per column
        # (tolerances.LEARNING: 1e-7 in the controller, the angles and speeds, 1e-6 in the
        # memory, 1e-4 in the positions and times, the gradient 1e-2 of max(1, |g|)), state
        # "equals the release": the stored code met them, and the current code meets them
        # (tests/test_golden_learning.py), each against the release, so the two are within
        # twice those tolerances of each other (the triangle inequality). Measured: up to
        # 1.7 times them in this run (step energy), after the loops became one kernel.
        if k == "grad":
            scale = np.maximum(1.0, np.abs(ref[k]).max(axis=-1, keepdims=True))
            assert np.all(np.abs(got[k] - ref[k]) <= 2 * tol.GRADIENT_RELATIVE * scale), k
        else:
            err = np.abs(got[k] - ref[k]).reshape(len(ref[k]), -1)
            bound = 2 * _golden_tolerance(k, err.shape[1])
            assert np.all(err <= bound), (k, (err / bound).max(axis=0))


def _golden_tolerance(field: str, n: int) -> np.ndarray:
    """The golden learning tolerance of each of a record's ``n`` columns (``field_1`` ...
    ``field_n`` in the golden files; ``field`` alone when it has one)."""
    names = [field] if n == 1 else [f"{field}_{i}" for i in range(1, n + 1)]
    return np.asarray([tol.LEARNING[c] for c in names])


# --- parameters, validation, context -------------------------------------------

def test_set_of_the_per_leg_foot_mass():
    sets = cli.parse_sets(["body.foot_mass=0.05,0.07", "body.added_mass=0.01,0"])
    p = replace_params(lj.Params(), **sets)
    np.testing.assert_array_equal(p.body.foot_mass, [0.05, 0.07])
    np.testing.assert_array_equal(p.body.added_mass, [0.01, 0.0])
    validate_params(p)
    with pytest.raises(ValueError, match="body.foot_mass.*2 comma-separated"):
        cli.parse_sets(["body.foot_mass=0.05"])
    assert "body.foot_mass" in lj.params.describe()


@pytest.mark.parametrize("name, value, match", [
    ("body.foot_mass", [0.05, -0.01], r"'body.foot_mass'=\[0.05, -0.01\] is out of its allowed range \[0.005, 0.2\]"),
    ("body.foot_mass", [0.05, 0.05, 0.05], r"'body.foot_mass': expected shape \(2,\)"),
    ("body.added_mass", [0.2, 0.0], r"'body.added_mass'.*allowed range \[0.0, 0.1\]"),
    ("body.added_on", -1.0, r"'body.added_on'.*allowed range \[0.0, inf\]"),
    ("body.added_mass", [np.nan, 0.0], r"'body.added_mass': NaN"),
])
def test_validation_names_the_field_and_range(name, value, match):
    with pytest.raises(ValueError, match=match):
        validate_params(replace_params(lj.Params(), **{name: value}))


def test_config_context_is_validated():
    with pytest.raises(ValueError, match=r"config context='speed': unknown component 'speed' in "
                                         r"slot 'context'; known: belt_speeds, foot_mass"):
        lj.Config(context="speed")


def test_foot_masses_and_context_over_time():
    body = replace_params(lj.Params(), **{"body.added_mass": [0.01, 0.0], "body.added_on": 10.0,
                                          "body.added_off": 20.0}).body
    cfg = lj.Config()

    def context(name, t):
        c = lj.registry.get(name, "context")
        return c.call("sense", (), Sense(TIED, jnp.asarray(t), cfg), lj.Params(body=body))[1]

    for t, want in [(0.0, 0.0), (10.0, 0.01), (19.9, 0.01), (20.0, 0.0)]:
        np.testing.assert_array_equal(swing.foot_masses(body, t), [0.05 + want, 0.05])
        np.testing.assert_array_equal(context("foot_mass", t).value, [want, 0.0])
    np.testing.assert_array_equal(context("foot_mass", 0.0).anchor, [0.0, 0.0])
    np.testing.assert_array_equal(context("belt_speeds", 0.0).anchor, C.CONTEXT_ANCHOR)


def test_landing_geometry():
    """D = D_cmd - (1 - m0/m)(D_prev + D_cmd); bitwise the command at m = m0."""
    st = swing.SwingState(jnp.asarray(0.64))
    u = controller.Controls(jnp.asarray(0.33), jnp.asarray(0.15))
    same, st0 = swing.land(st, u, jnp.asarray(C.FOOT_MASS))
    assert same.theta_end == u.theta_end and same.push_off == u.push_off
    heavy, st1 = swing.land(st, u, jnp.asarray(0.06))
    D_cmd = 2 * np.sin(0.33)
    want = D_cmd - (1 - 0.05 / 0.06) * (0.64 + D_cmd)
    # sin of an arcsin increment against the same formula in numpy: a few eps; 1e-12 loose.
    np.testing.assert_allclose(2 * np.sin(heavy.theta_end), want, rtol=1e-12)
    np.testing.assert_allclose(st1.D_prev, want, rtol=1e-12)


# --- the jump without learning ---------------------------------------------------

def _release_run():
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_release", os.path.join(
        DATA, "make_foot_mass_release.py"))
    make = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make)
    return make


def test_added_mass_jumps_step_length_asymmetry_without_learning():
    """Learning and memory off, mass on foot 1 (then on foot 2) from t = 30 to 100 (strides
    ~8 to ~27) on tied belts: the feedback controller alone walks asymmetrically at once.
    (Same strides, window, records and knot times as the release run above, so the
    compiled program is reused.)"""
    make = _release_run()
    k = make.schedule()
    tied = sch.BeltSchedule(t=k.t, v=jnp.full_like(k.v, -0.35))
    base = lj.Params(learning_rate=0.0, memory_rate=0.0, memory_formation_rate=0.0)
    sla, t = {}, None
    for leg, added in ((1, [0.005, 0.0]), (2, [0.0, 0.005])):
        p = replace_params(base, **{"body.added_mass": added, "body.added_on": 30.0,
                                    "body.added_off": 100.0})
        res = lj.simulate(jax.random.key(make.SEED), p, tied, lj.Config(
            n_strides=make.N_STRIDES, window=make.WINDOW, record=make.FIELDS))
        sla[leg] = np.asarray(measures.step_length_asymmetry(res.records["theta_end"]))
        t = np.concatenate([[0.0], np.asarray(res.records["t_end"])[:-1]])   # stride starts
    before, on, after = t < 30.0, (t >= 30.0) & (t < 100.0), t >= 100.0
    assert before.sum() > 5 and on.sum() > 15 and after.sum() > 8
    # Foot 1 loaded: its (even) step is shorter at once, so (D_even - D_odd)/sum < 0.
    # Here: before -1.7e-4 (exploration noise), first loaded stride -0.100, loaded
    # median -0.111 and +0.111 mirrored (0.1% apart), after 1.6e-4; the bounds are half the
    # jump, 5% of it (50x the mirror's gap) and 6-13x the noise.
    assert abs(np.median(sla[1][before])) < 1e-3
    assert sla[1][np.argmax(on)] < -0.05, sla[1][np.argmax(on)]
    assert np.median(sla[1][on]) < -0.05
    # Foot 2 loaded: the mirror image (belt-1 convention flips sign).
    assert np.median(sla[2][on]) > 0.05
    np.testing.assert_allclose(np.median(sla[2][on]), -np.median(sla[1][on]), rtol=0.05)
    # Without learning nothing was stored: removal brings symmetry back.
    assert abs(np.median(sla[1][after][3:])) < 2e-3


# --- the claims (slow): both objectives, one population each ----------------------

def _windows(df):
    """Population-median step length asymmetry per stride, cut into windows of each phase."""
    med = df.groupby("stride").step_length_asymmetry.median()
    phase = df.groupby("stride").phase.first()
    w = {}
    for label in ("baseline", "adaptation", "post-adaptation"):
        m = med[phase == label].to_numpy()
        k = len(m)
        w[label] = dict(first=np.median(m[:5]), early=np.median(m[5:50]),
                        mid=np.median(m[k // 2 - 50:k // 2 + 50]), late=np.median(m[-100:]))
    return w


@functools.lru_cache(maxsize=None)
def claims(name, seed):
    """Phase windows of ``name`` at ``seed`` (seeds.PER_SEED participants, one population)."""
    return _windows(_tables(name)[seed])


@functools.lru_cache(maxsize=None)
def _tables(name):
    return seeds.run(experiments.get(name))[1]


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
@pytest.mark.parametrize("name", ["foot-mass", "foot-mass-symmetry"])
def test_added_mass_jumps_negative_then_adapts_toward_symmetry(name, seed):
    w = claims(name, seed)
    # Measured (16 participants, docs/beyond/foot-mass.md): jump -0.11, late/early 0.66
    # (energy) and 0.22 (energy + symmetry); after removal early +0.040 / +0.086, late/early
    # 5% / 1%. Bounds: about half the jumps, 0.8 and 0.25 above the ratios; baseline 2e-3 is
    # ~10x the exploration noise of a median.
    assert abs(w["baseline"]["late"]) < 2e-3
    a = w["adaptation"]
    assert a["first"] < -0.05 and a["early"] < -0.05, a
    # Gradually toward symmetry: |SLA| shrinks through the phase, same sign.
    assert abs(a["early"]) > abs(a["mid"]) > abs(a["late"]) > 0, a
    assert a["late"] < 0 and abs(a["late"]) < 0.8 * abs(a["early"]), a


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
@pytest.mark.parametrize("name", ["foot-mass", "foot-mass-symmetry"])
def test_removal_jumps_to_the_opposite_side_then_de_adapts(name, seed):
    w = claims(name, seed)["post-adaptation"]
    # Measured (docs): after removal +0.042 / +0.089 first, early +0.040 / +0.086, late
    # +0.002 / +0.001 (5% / 1% of early); the bounds are below each.
    assert w["first"] > 0.01 and w["early"] > 0.02, w
    assert abs(w["late"]) < 0.25 * w["early"], w


@pytest.mark.slow
def test_a_self_consistent_landing_does_not_exist_at_the_experiments_mass():
    """Where the coasting foot meets the leading leg (analysis/foot_mass.py): at the default
    mass the planned landing (roots beyond the mid-stance pass); 2% heavier, a landing far
    shorter than the swing model's; 10% heavier (the experiments' added mass), none: the
    foot never gets ahead of the leg's landing point (docs/beyond/foot-mass.md)."""
    from locad_jax.analysis import foot_mass as fm

    base = fm.landing(0.0)
    # Roots are grid points 0.005 apart (analysis/foot_mass.py): one cell plus 20%. Measured
    # (docs): lead 0.040, 2% heavier 0.076 short, 10% heavier mismatch 0.143; bounds below.
    assert abs(base.roots[-1] - base.theta_cmd) < 0.006 and base.mismatch == 0.0
    assert 0.0 < base.lead < 0.1          # the default foot is barely ahead during the swing
    two = fm.landing(0.02)
    assert len(two.roots) == 2 and two.roots[-1] < two.theta_planned - 0.05
    ten = fm.landing(0.1)
    assert ten.roots == () and ten.mismatch > 0.1


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
def test_step_time_asymmetry_becomes_positive(seed):
    """Fig. 2b: "step time asymmetry becomes positive" on loading, in the release's sign
    (step_time_asymmetry_release, -(T_loaded - T_unloaded)/(sum) of stance times), which the
    paper's figures come from; in eq. 9's sign, with the loaded leg as the fast one (the
    convention under which step length asymmetry "becomes negative"), it is negative."""
    df = _tables("foot-mass")[seed]
    loaded = df[df.phase == "adaptation"]
    s = np.sort(loaded.stride.unique())
    early = loaded[loaded.stride.isin(s[5:50])].groupby("stride").median(numeric_only=True)
    # Measured +0.03 (docs/beyond/foot-mass.md); 0.01 is a third of it. Then: default rtol,
    # a sign flip (exact).
    assert early.step_time_asymmetry_release.median() > 0.01
    np.testing.assert_allclose(early.step_time_asymmetry, -early.step_time_asymmetry_release)
