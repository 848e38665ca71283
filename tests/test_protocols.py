"""Every release run type: schedule, settings and strides against PROTOCOLS.md's JSONs."""

import glob
import json
import os

import numpy as np
import pytest

import locad_jax as lj
from locad_jax.model import constants as C
from locad_jax.workflows import experiments as ex


def _jsons(ref_dir):
    files = sorted(glob.glob(os.path.join(ref_dir, "..", "spec", "protocols", "*.json")))
    assert len(files) == 45
    return {os.path.basename(f)[:-5]: json.load(open(f)) for f in files}


@pytest.fixture(scope="module")
def release(ref_dir):
    return _jsons(ref_dir)


SETTING = {"LearningRate": "learning_rate", "LearningRateTowardMemory": "memory_rate",
           "LearningRateForMemoryFormationUpdates": "memory_formation_rate",
           "noiseEnergySensory_Multiplicative": "energy_noise_mult",
           "noiseEnergySensory_Additive": "energy_noise_add",
           "velocitySensoryNoise": "velocity_noise", "lambdaEnergyVsSymmetry": "lambda_energy",
           "nominalEnergy": "nominal_energy", "gainScaling": "gain_scaling"}


def test_every_run_type_has_an_experiment(release):
    assert set(release) == set(ex.ALIASES)
    # The release's 45 run types, each once; experiments beyond the release have no alias.
    assert len([e for e in ex.REGISTRY.values() if e.alias]) == 45


def test_noiseless_schedules_match(release):
    for alias, d in release.items():
        e = ex.get(alias)
        if e.protocol.noise is not None:
            continue
        # The JSONs print 17 digits; times to ~1e4 computed in another order differ by a few ulp
        # (~2e-12); 1e-9 is a loose bound.
        np.testing.assert_allclose(e.protocol.knots(), np.asarray(d["schedule"]), atol=1e-9,
                                   rtol=0, err_msg=alias)


def test_settings_strides_and_devices_applied(release):
    for alias, d in release.items():
        e = ex.get(alias)
        assert e.n_strides == d["numIterations"], alias
        p = e.params()
        for key, field in SETTING.items():
            if key in d:
                # Decimal settings parsed against the registry's constants: exact or one rounding.
                assert float(getattr(p, field)) == pytest.approx(d[key], rel=1e-12), (alias, key)
        if "gainScaling" not in d:
            assert p.gain_scaling == 1.0
        exo = d.get("exo")
        if exo:
            # As above: decimals parsed against constants, exact or one rounding.
            assert [float(x) for x in p.exo] == pytest.approx(exo, rel=1e-12), alias
        else:
            assert float(p.exo.magnitude) == 0.0
        assert e.learning_rate_spread == d.get("participant_learning_rate_spread", 0.0), alias


def test_learning_rate_spread_draws():
    e = ex.get("figure6aInterferenceMaloneBastianTATATA")
    params, _ = e.population(lj.participant_keys(0, 4000))
    lr = np.asarray(params.learning_rate)
    assert lr.shape == (4000,)
    z = lr / 1.2e-4 - 1.0
    # 4000 draws of 0.25 N(0, 1): the mean's standard error is 0.004 (bound: 5 SE), the
    # SD's relative one 1/sqrt(2 N) = 0.011 (bound: 4.5 SE).
    assert abs(z.mean()) < 0.02 and abs(z.std() / 0.25 - 1) < 0.05


@pytest.mark.parametrize("alias", ["figure7aAbruptNoisy", "figure7bGradualNoisy"])
def test_noisy_recipe(release, alias):
    e = ex.get(alias)
    d = release[alias]
    proto = e.protocol
    rec = proto.noise
    su, tu = C.speed_unit(), C.time_unit()
    base = proto.knots()
    keys = lj.participant_keys(1, 400)
    _, sched = e.population(keys)
    t, v = np.asarray(sched.t), np.asarray(sched.v)
    ref = np.asarray(d["schedule"])
    # Same knot times as the release's realization, for every participant.
    assert t.shape == (400, ref.shape[0])
    # Knot times t0 + k dt (~5e3, ulp 9e-13) against the JSON's 17 digits; 1e-9 is loose.
    np.testing.assert_allclose(t[0], ref[:, 0], atol=1e-9)
    assert (t == t[0]).all()
    n0 = rec.first_knot
    stretch = slice(n0, t.shape[1] - (base.shape[0] - rec.last_knot - 1))
    tn = t[0, stretch]
    # Differences of t0 + k dt, each rounded once at t <= 4.6e3 (ulp 9e-13): <= ~1.4e-12
    # absolute on dt = 3.86, 3.6e-13 relative; 1e-12 is ~3x that worst case.
    np.testing.assert_allclose(np.diff(tn)[:-1], rec.dt_s / tu, rtol=1e-12)
    b1 = np.interp(tn, base[:, 0], base[:, 1])
    b2 = np.interp(tn, base[:, 0], base[:, 2])
    dev = v[:, stretch, 0] - b1
    # First two and last two knots of the stretch carry no noise (the acceleration
    # limit, applied in sequence, may keep a clipped walk from returning at once).
    # Zeroed noise on a constant stretch (np.interp of equal values): exact; 1e-12 guards.
    np.testing.assert_allclose(dev[:, [0, 1]], 0.0, atol=1e-12)
    at_base = np.all(np.abs(dev[:, [-2, -1]]) < 1e-12, axis=1)
    assert at_base.all() if rec.max_accel is None else at_base.mean() > 0.8
    outside = np.r_[0:n0, n0 + len(tn):t.shape[1]]
    # Outside the stretch the base knots are copied: exact against the JSON's 17 digits.
    np.testing.assert_allclose(v[:, outside], np.broadcast_to(ref[outside, 1:], v[:, outside].shape),
                               atol=1e-9)
    if rec.max_accel is None:
        sd = dev[:, 2:-2].std()
        # 400 x ~200 Gaussian knots: the SD's relative standard error is 0.0025 (bound: 8 SE), the
        # mean's 0.0035 SD (bound: 2.8 SE); then v2 / v1 kept: a few roundings (1e-12 loose).
        assert abs(sd / (rec.sd_mps / su) - 1) < 0.02
        assert abs(dev[:, 2:-2].mean()) < 0.01 * rec.sd_mps / su
        np.testing.assert_allclose(v[:, stretch, 1], b2 * v[:, stretch, 0] / b1, rtol=1e-12)
    else:
        amax = rec.max_accel * C.LEG_LENGTH / C.GRAVITY
        acc = np.abs(np.diff(v[:, stretch, 0], axis=1)) / np.diff(tn)
        # The clip holds exactly up to rounding of dv / dt (~2e-13 relative); 1e-9 is loose.
        assert acc.max() <= amax * (1 + 1e-9)
        # Clipping is active about as often as in the release's realization (4.9%).
        ref_acc = np.abs(np.diff(ref[stretch, 1])) / np.diff(tn)
        # The release's single realization: 4.9% of ~490 steps, a standard error of 20% relative;
        # 0.3 is 1.5 of those, and the SD ratio's 10% is ~3 SE (1/sqrt(2 x 490) = 3.2%). The
        # floor and belt 2 are exact up to one rounding (1e-12 guards).
        frac, ref_frac = (acc > 0.99 * amax).mean(), (ref_acc > 0.99 * amax).mean()
        assert 0.02 < ref_frac and abs(frac / ref_frac - 1) < 0.3
        assert v[:, stretch, 0].min() >= -rec.floor_mps / su - 1e-12
        np.testing.assert_allclose(v[:, stretch, 1], np.broadcast_to(b2, (400, len(b2))),
                                   atol=1e-12)   # belt 2 untouched
        # Same spread as the release's realization.
        ref_dev = ref[stretch, 1] - b1
        assert abs(dev[:, 2:-2].std() / ref_dev[2:-2].std() - 1) < 0.1


def test_toml_experiment(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text('name = "mine"\nstrides = 60\nspeeds_in = "m/s"\n[settings]\n'
                 'learning_rate = 2e-4\n[[phase]]\nseconds = 30\nv1 = 1.1\n'
                 '[[phase]]\nminutes = 1\nv1 = 1.5\nv2 = 0.75\nlabel = "split"\n')
    e = ex.load_toml(f)
    assert e.params().learning_rate == 2e-4
    k = e.protocol.knots()
    # Default rtol 1e-7: unit conversions and back (two roundings).
    np.testing.assert_allclose(k[:, 0] * C.time_unit(), [0, 30, 40, 100])
    np.testing.assert_allclose(k[-1, 1:] * C.speed_unit(), [-1.5, -0.75])
    f.write_text('name = "bad"\nstrides = 10\n[settings]\nlearnin_rate = 1\n[[phase]]\n'
                 'seconds = 1\nv1 = 0.35\n')
    with pytest.raises(ValueError, match="learnin_rate"):
        ex.load_toml(f)


def test_experiments_page_is_current():
    here = os.path.dirname(__file__)
    from locad_jax.workflows.experiments import docs

    with open(os.path.join(here, "..", "docs", "EXPERIMENTS.md")) as f:
        text = f.read()
    assert docs.BEGIN in text and text == docs.page(text)
