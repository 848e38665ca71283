"""Invariants, equivalences, falls, recording and bad inputs of the core."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import locad_jax as lj
from locad_jax.model import constants as C
from locad_jax.model import controller
from locad_jax.model import noise as nm
from locad_jax.model import schedule as sch
from locad_jax.model.components import sensing
from locad_jax.model import stride as strides
from locad_jax.model import walker
from locad_jax.model.params import as_arrays

SPLIT = lj.make_schedule([[0, -0.375, -0.375], [20, -0.375, -0.375], [30, -0.5, -0.25],
                          [1e4, -0.5, -0.25]])
CFG = lj.Config(n_strides=40)
TIED = lj.make_schedule([[0, -0.35, -0.35]])
STEP_CFG = lj.resolve(lj.Config(), SPLIT, lj.Params())


def controlled_step(s, nom, t, odd, schedule=SPLIT, config=STEP_CFG, gains=C.GAINS):
    """Controller then plant for one step, no sensory noise or devices."""
    v = sch.speed(schedule, t, 0 if odd else 1)
    u = controller.controls(sensing.Observation(s, s[1], s[1] + v), nom, jnp.asarray(gains))
    return walker.step(s, u, t, odd, walker.Environment(schedule), nom[3], config)


def _close(a, b, name):
    """Equal up to the last bits of arithmetic compiled differently (another batch shape,
    another program), which differ by an ulp or so (eps = 2.2e-16) per operation.

    The states, times and controllers then differ by rounding accumulated over the strides
    and by the learner's steps (learning rate x gradient, a fraction ~1e-3 of their scale
    per stride) over the ~10 strides of learning in these 40 strides: well below 1e-9
    relative. The learner's fit amplifies differences in its inputs by the square of its
    condition number (about 1e3 for the scaled regressors at the nearly collinear strides
    after the split), and the memory's forward differences (step 1e-4) by about 1e4: so
    its gradient and the memory's slopes may differ by ~1e6 times the states' rounding
    (~1e-12 relative), hence 1e-5.
    """
    loose = ("grad", "memory_cos", "memory_M", "memory_e")
    rtol, atol = (1e-5, 1e-9) if name in loose else (1e-9, 1e-12)
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=rtol, atol=atol, err_msg=name)


# --- invariants -------------------------------------------------------------

def test_tied_default_walk_is_periodic_and_symmetric():
    pa = as_arrays(lj.Params())
    s = jnp.asarray(C.INITIAL_STATE)
    p = jnp.asarray(C.DEFAULT_P)
    cfg = lj.resolve(lj.Config(), TIED, lj.Params())
    walk = jax.jit(lambda s, t: strides.walk(s, p, t, pa, jnp.zeros(2), TIED, cfg))
    t = jnp.asarray(0.0)
    thetas = []
    for _ in range(5):
        s_next, outs = walk(s, t)
        thetas.append(np.asarray(outs.theta_end))
        t = outs.t_midstance[1]
    # The release's INITIAL_STATE and DEFAULT_P are its gait only to their solver's precision:
    # odd/even controller entries differ by up to 3.8e-7, a walk returns within 1.3e-7 and
    # the steps' angles differ by 2.3e-7 (measured); 1e-6 is ~4x that, not rounding.
    np.testing.assert_allclose(np.asarray(s_next)[[0, 1, 4]], C.INITIAL_STATE[[0, 1, 4]], atol=1e-6)
    th = np.array(thetas)
    np.testing.assert_allclose(th[:, 0], th[:, 1], atol=1e-6)
    assert np.ptp(th[:, 0]) < 1e-6


def test_step_energy_terms_are_nonnegative_and_add_up():
    nom = jnp.concatenate([jnp.asarray(C.DEFAULT_P[:3]), jnp.zeros(2)])
    rng = np.random.default_rng(1)
    for _ in range(5):
        s = jnp.asarray(C.INITIAL_STATE + rng.normal(0, 0.01, 5) * [0, 1, 1, 1, 1])
        _, o = controlled_step(s, nom, jnp.asarray(25.0), True)
        assert not bool(o.fallen)
        assert float(o.work_pushoff) >= 0 and float(o.work_heelstrike) >= 0
        assert float(o.swing_cost) > 0
        total = C.B_POS * o.work_pushoff + C.B_NEG * o.work_heelstrike + o.swing_cost
        # A 4-term sum of non-negative terms in another grouping: <= 3 eps; 1e-14 is ~45 eps.
        np.testing.assert_allclose(float(o.energy), float(total), rtol=1e-14)
        # The same T1 + T2 the step computes: equal bits expected; 1e-14 is ~45 eps.
        np.testing.assert_allclose(float(o.step_time),
                                   float(o.first_half_time + o.second_half_time), rtol=1e-14)


def test_physical_second_half_option_differs_only_on_split_belts():
    nom = jnp.concatenate([jnp.asarray(C.DEFAULT_P[:3]), jnp.zeros(2)])
    s = jnp.asarray(C.INITIAL_STATE)
    out = {}
    for phys in (False, True):
        cfg = STEP_CFG.replace(physical_second_half=phys)
        out[phys] = [controlled_step(s, nom, jnp.asarray(5.0), False, schedule, cfg)[0]
                     for schedule in (TIED, SPLIT)]
    # Tied belts: both options read equal belt speeds, so equal bits; 1e-14 is ~45 eps of
    # the O(1) state entries.
    np.testing.assert_allclose(out[False][0], out[True][0], atol=1e-14)
    # Even step at t=5 on SPLIT is still tied; at 40 the belts differ.
    s40 = {phys: controlled_step(s, nom, jnp.asarray(40.0), False, SPLIT,
                                 STEP_CFG.replace(physical_second_half=phys))[0]
           for phys in (False, True)}
    # Measured effect 0.14 (foot position); 1e-3 is 140x below it.
    assert abs(float(s40[False][2] - s40[True][2])) > 1e-3


# --- equivalences -------------------------------------------------------------

@pytest.fixture(scope="module")
def population():
    keys = lj.participant_keys(3, 3)
    lr = jnp.asarray([1.2e-4, 3e-4, 6e-5])
    params = lj.Params(learning_rate=lr)
    return keys, lr, lj.simulate_population(keys, params, SPLIT, CFG)


def test_population_row_equals_single(population):
    keys, lr, pop = population
    for i in range(3):
        one = lj.simulate(keys[i], lj.Params(learning_rate=float(lr[i])), SPLIT, CFG)
        for k in one.records:
            _close(pop.records[k][i], one.records[k], k)
    assert not bool(pop.fallen.any())


def test_same_key_same_result_at_any_batch_size(population):
    keys, lr, pop = population
    small = lj.simulate_population(lj.participant_keys(3, 2), lj.Params(learning_rate=lr[:2]),
                                   SPLIT, CFG)
    for k in small.records:
        _close(small.records[k], pop.records[k][:2], k)


def test_scan_equals_python_loop():
    key = lj.participant_keys(5, 1)[0]
    res = lj.simulate(key, lj.Params(), SPLIT, CFG)
    pa = as_arrays(lj.Params())
    p0 = jnp.asarray(C.DEFAULT_P)
    cfg = lj.resolve(CFG, SPLIT, lj.Params())
    step = jax.jit(lambda c, z: strides.stride(c, z, pa, SPLIT, p0, cfg))
    carry = strides.init_carry(SPLIT, cfg)
    for i in range(CFG.n_strides):
        carry, rec = step(carry, nm.draw(key, i))
        for k in ("p_good", "J", "grad", "memory_M", "state"):
            _close(rec[k], res.records[k][i], k)
    assert float(jnp.abs(res.records["grad"][-1]).max()) > 0   # the learner was active


def test_chunked_run_equals_whole_run():
    key = lj.participant_keys(9, 1)[0]
    whole = lj.simulate(key, lj.Params(), SPLIT, CFG)
    half = lj.Config(n_strides=20)
    a = lj.simulate(key, lj.Params(), SPLIT, half)
    b = lj.simulate(key, lj.Params(), SPLIT, half, carry=a.carry)
    for k in whole.records:
        _close(np.concatenate([a.records[k], b.records[k]]), whole.records[k], k)
    np.testing.assert_array_equal(np.concatenate([a.stride, b.stride]), np.arange(40))


def test_record_every_and_fields():
    key = lj.participant_keys(4, 1)[0]
    full = lj.simulate(key, lj.Params(), SPLIT, CFG)
    sparse_cfg = lj.Config(n_strides=40, record=("J", "p_good"), record_every=7)
    sparse = lj.simulate(key, lj.Params(), SPLIT, sparse_cfg)
    assert set(sparse.records) == {"J", "p_good"}
    np.testing.assert_array_equal(np.asarray(sparse.stride), np.arange(0, 40, 7))
    _close(sparse.records["J"], full.records["J"][::7], "J")
    _close(sparse.carry.p_good, full.carry.p_good, "p_good")


# --- falls ------------------------------------------------------------------

def test_fall_is_flagged_frozen_and_isolated():
    keys = lj.participant_keys(11, 3)
    gains = jnp.asarray([1.0, 0.0, 1.0])
    pop = lj.simulate_population(keys, lj.Params(gain_scaling=gains), SPLIT, CFG)
    fallen = np.asarray(pop.fallen)
    assert fallen.tolist() == [False, True, False]
    fs = int(pop.fall_stride[1])
    assert 0 <= fs < 40
    assert np.isnan(np.asarray(pop.records["J"][1, fs:])).all()
    assert np.isfinite(np.asarray(pop.records["J"][1, :fs])).all()
    assert np.asarray(pop.records["fallen"][1, fs:]).all()
    assert not np.asarray(pop.records["fallen"][1, :fs]).any()
    assert np.isfinite(np.asarray(pop.carry.s[1])).all()   # frozen, not NaN
    alone = lj.simulate_population(keys[jnp.asarray([0, 2])], lj.Params(), SPLIT, CFG)
    _close(np.asarray(pop.records["J"])[[0, 2]], alone.records["J"], "J")



def test_a_fallen_walkers_carry_is_the_one_it_had_at_the_start_of_its_fall_stride():
    """Every state is frozen at a fall, also those a component keeps itself (the learner's
    window: ``Component.keeps_when_stopped``, which the stride's freeze skips)."""
    keys = lj.participant_keys(11, 3)
    gains = jnp.asarray([1.0, 0.0, 1.0])
    pop = lj.simulate_population(keys, lj.Params(gain_scaling=gains), SPLIT, CFG)
    fs = int(pop.fall_stride[1])
    assert 0 < fs < 40
    before = lj.simulate_population(keys, lj.Params(gain_scaling=gains), SPLIT,
                                    lj.Config(n_strides=fs))
    assert not bool(before.fallen[1])
    flags = ("i", "fallen", "fall_stride", "fall_cause")
    got = {k: v for k, v in pop.carry._asdict().items() if k not in flags}
    want = {k: v for k, v in before.carry._asdict().items() if k not in flags}
    paths = jax.tree_util.tree_flatten_with_path(got)[0]
    assert any("window" in jax.tree_util.keystr(p) for p, _ in paths)
    for (path, a), b in zip(paths, jax.tree_util.tree_leaves(want)):
        name = jax.tree_util.keystr(path)
        _close(np.asarray(a)[1], np.asarray(b)[1],
               "memory_M" if "memory" in name or name.endswith(".g") else name)

# --- differentiability ------------------------------------------------------

def test_grad_through_a_step_matches_finite_difference():
    s = jnp.asarray(C.INITIAL_STATE)

    def energy(P_n):
        nom = jnp.stack([C.DEFAULT_P[0], C.DEFAULT_P[1], P_n, 0.0, 0.0])
        return controlled_step(s, nom, jnp.asarray(25.0), True)[1].energy

    g = float(jax.grad(energy)(C.DEFAULT_P[2]))
    h = 1e-6
    fd = float((energy(C.DEFAULT_P[2] + h) - energy(C.DEFAULT_P[2] - h)) / (2 * h))
    assert np.isfinite(g)
    # Central difference, h = 1e-6: rounding eps |E| / h ~ 3e-11 of g (E 0.15, g 1.08),
    # truncation ~h^2 (1e-12); here 4.5e-11. 1e-6 is a loose bound.
    np.testing.assert_allclose(g, fd, rtol=1e-6)


# --- bad inputs ---------------------------------------------------------------

@pytest.mark.parametrize("params, field", [
    (lj.Params(learning_rate=-1.0), "learning_rate"),
    (lj.Params(exploration=float("nan")), "exploration"),
    (lj.Params(lambda_energy=1.5), "lambda_energy"),
    (lj.Params(memory_rate=np.ones(3)), "memory_rate"),
    (lj.Params(exo=lj.Exoskeleton(half_width=0.0)), "exo.half_width"),
])
def test_bad_params_rejected_naming_the_field(params, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        lj.simulate(jax.random.key(0), params, SPLIT, CFG)


def test_bad_config_and_inputs_rejected():
    with pytest.raises(ValueError, match="memory_derivative"):
        lj.Config(memory_derivative="central")
    with pytest.raises(ValueError, match="record"):
        lj.Config(record=("J", "nonsense"))
    with pytest.raises(ValueError, match="n_strides"):
        lj.Config(n_strides=0)
    with pytest.raises(ValueError, match="schedule"):
        lj.make_schedule([[0, 1.0]])
    with pytest.raises(ValueError, match="schedule"):
        lj.make_schedule([[5, -0.3, -0.3], [1, -0.3, -0.3]])
    bad_noise = nm.Noise(jnp.zeros((40, 7)), jnp.zeros((40, 2)), jnp.zeros(40), jnp.zeros(40),
                         jnp.zeros((40, 2)))
    with pytest.raises(ValueError, match="explore"):
        lj.simulate(None, lj.Params(), SPLIT, CFG, noise=bad_noise)
    with pytest.raises(ValueError, match="learning_rate"):
        lj.simulate_population(lj.participant_keys(0, 3), lj.Params(learning_rate=jnp.ones(2)),
                               SPLIT, CFG)
    with pytest.raises(ValueError, match="unknown parameter"):
        lj.replace_params(lj.Params(), learnin_rate=1.0)


@pytest.mark.slow
def test_grad_through_a_whole_adaptation():
    """jax.grad through simulate (40 strides, learner active) matches finite
    differences. With the half steps' Jacobian rule, as reverse mode uses it
    (plain autodiff's transpose of the half step: tests/test_differentiable.py);
    the reverse pass compiles in about 80 s on 2 cores instead of 3-6 min."""
    key = lj.participant_keys(2, 1)[0]
    cfg = lj.Config(n_strides=40, record=("J",), half_step_jacobian=True)

    def mean_cost(gain):
        return jnp.mean(lj.simulate(key, lj.Params(gain_scaling=gain), SPLIT, cfg).records["J"][-5:])

    g = float(jax.grad(mean_cost)(1.0))
    assert np.isfinite(g) and g != 0.0
    h = 1e-6
    fd = float((mean_cost(1.0 + h) - mean_cost(1.0 - h)) / (2 * h))
    # Central difference, h = 1e-6 through 40 strides: the cost's rounding (~1e-12 relative
    # after the learner's fits, _close above) over h gives ~1e-6; 1e-4 is 100x that.
    np.testing.assert_allclose(g, fd, rtol=1e-4)
