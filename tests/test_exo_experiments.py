"""Step-frequency-dependent exoskeleton, metronome pacing and device delay (Fig. 4e,
Supp. Fig. 7): parameter validation, bitwise defaults, the mechanisms, and the claims
on small populations (slow)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import locad_jax as lj
from locad_jax.model import constants as C
from locad_jax.workflows import experiments as ex
from locad_jax.model.components import pacing
from locad_jax.workflows import runner
from locad_jax.model.components.devices import delayed, frequency

KEY = jax.random.key(3)
TIED = lj.make_schedule([[0, -0.40, -0.40]])
TU = C.time_unit()


# --- validation ---------------------------------------------------------------------

@pytest.mark.parametrize("change, field", [
    ({"exo_freq.width": 0.0}, "exo_freq.width"),
    ({"exo_freq.target_frequency": -0.5}, "exo_freq.target_frequency"),
    ({"exo_freq.speed": 0.0}, "exo_freq.speed"),
    ({"exo_freq.delay": 4.5}, "exo_freq.delay"),
    ({"exo_freq.delay": -0.1}, "exo_freq.delay"),
    ({"exo_delayed.delay": 1.5}, "exo_delayed.delay"),
    ({"metronome.gain": -0.01}, "metronome.gain"),
    ({"metronome.depth": -0.95}, "metronome.depth"),
    ({"metronome.center_frequency": 0.0}, "metronome.center_frequency"),
    ({"metronome.cycles": -1.0}, "metronome.cycles"),
])
def test_new_parameters_are_validated(change, field):
    params = lj.replace_params(lj.Params(), **change)
    with pytest.raises(ValueError, match=field.replace(".", r"\.") + r".*allowed range"):
        lj.simulate(KEY, params, TIED, lj.Config(n_strides=2))


def test_pacing_config_is_validated():
    with pytest.raises(ValueError, match=r"config pacing=\('drum',\).*unknown component 'drum' "
                                         r"in slot 'pacing'; known: metronome"):
        lj.Config(pacing="drum")
    assert lj.Config(pacing="metronome").pacing == ("metronome",)


# --- defaults keep the release's walker ---------------------------------------------------

def test_absent_device_and_silent_metronome_leave_the_walker_bitwise():
    """Inactive frequency exoskeleton (magnitude 0, other fields changed) and a metronome
    the walker ignores (gain 0) give the release's numbers exactly."""
    cfg = lj.Config(n_strides=8)
    ref = lj.simulate(KEY, lj.Params(), TIED, cfg)
    odd = lj.replace_params(lj.Params(), **{"exo_freq.target_frequency": 0.7,
                                            "exo_freq.delay": 2.0, "metronome.depth": 0.3,
                                            "metronome.center_frequency": 0.7})
    paced = cfg.replace(pacing=("metronome",))
    assert lj.resolve(paced, TIED, odd).devices == ()
    silent = lj.simulate(KEY, odd, TIED, paced)
    for k in ("J", "p_good", "theta_end", "step_time", "state"):
        np.testing.assert_array_equal(np.asarray(silent.records[k]), np.asarray(ref.records[k]))


def test_delayed_exoskeleton_delay_interpolates_between_none_and_one_step():
    dev = lj.DelayedExoskeleton(magnitude=0.2, half_width=0.1, start_angle=0.1)
    prev, now = jnp.asarray(0.30), jnp.asarray(0.33)
    theta = jnp.linspace(-0.4, 0.4, 81)
    one = delayed.stance(dev, prev, now)                       # the default: one step
    np.testing.assert_array_equal(one.half_width, 0.1 * (now / prev))
    none = delayed.stance(dev._replace(delay=0.0), prev, now)    # no delay: the exoskeleton
    exo = lj.devices.exoskeleton.triangle(lj.Exoskeleton(magnitude=0.2))
    np.testing.assert_array_equal(none.torque(theta), exo.torque(theta))
    half = delayed.stance(dev._replace(delay=0.5), prev, now)
    np.testing.assert_allclose(half.start_angle, 0.1 * now / (0.5 * (prev + now)), rtol=1e-15)


def test_frequency_exoskeleton_reads_the_delayed_step():
    dev = lj.FrequencyExoskeleton(magnitude=0.1, target_frequency=0.6, width=0.05, speed=0.4)
    hist = jnp.asarray([0.31, 0.35, 0.29, 0.37])   # theta_e of steps k-1 .. k-4
    now = jnp.asarray(0.33)
    for d, want in ((0.0, 0.33), (1.0, 0.31), (2.0, 0.35), (0.5, 0.32), (1.5, 0.33),
                    (3.0, 0.29), (4.0, 0.37), (3.5, 0.33)):
        got = frequency.reference_angle(dev._replace(delay=d), hist, now)
        np.testing.assert_allclose(got, want, rtol=1e-14)
    # Peak assistance where the sensed step frequency is the target.
    th = jnp.arcsin(0.4 / (2 * 0.6))
    np.testing.assert_allclose(frequency.stance(dev, hist, th).magnitude, 0.1, rtol=1e-12)
    f = frequency.step_frequency(dev, now)
    np.testing.assert_allclose(frequency.stance(dev, hist, now).magnitude,
                               0.1 * np.exp(-0.5 * ((f - 0.6) / 0.05) ** 2), rtol=1e-12)
    np.testing.assert_allclose(frequency.update(dev, hist, now), [0.33, 0.31, 0.35, 0.29])


def test_metronome_beat_sweeps_and_is_silent_outside_its_window():
    m = lj.Params().metronome._replace(gain=0.05, start_time=10.0, end_time=110.0,
                                       center_frequency=0.6, depth=0.1, cycles=2.0)
    t = jnp.asarray([10.0, 22.5, 35.0, 47.5, 110.0])
    np.testing.assert_allclose(pacing.beat_frequency(m, t)[:4], [0.6, 0.66, 0.6, 0.54],
                               atol=1e-12)
    assert list(np.asarray(pacing.beating(m, jnp.asarray([9.9, 10.0, 109.9, 110.0])))) == [
        False, True, True, False]


def test_walker_tracks_a_steady_metronome():
    """With learning and memory off, the metronome alone brings the step frequency to its
    beat (within 1%), starting from the walker's own 0.589."""
    beat = 0.62
    params = lj.replace_params(
        lj.Params(learning_rate=0.0, memory_rate=0.0, memory_formation_rate=0.0),
        **{"metronome.gain": 0.05, "metronome.center_frequency": beat, "metronome.depth": 0.0})
    res = lj.simulate(KEY, params, TIED, lj.Config(n_strides=60, pacing="metronome"))
    f = 1.0 / np.asarray(res.records["step_time"]).mean(axis=1)
    assert abs(f[:3].mean() - 0.589) < 0.01
    assert abs(np.median(f[-15:]) / beat - 1.0) < 0.01


# --- the claims on small populations (slow) ----------------------------------------------

P = 8   # participants per population (a block of 16 rows costs the same)


def _summary(name, **settings):
    """Per-participant means of step frequency (steps per time unit) and energy rate over
    windows of each phase: {phase: {"early"|"late": DataFrame}}."""
    e = ex.get(name)
    if settings:
        e = e._replace(settings={**e.settings, **settings})
    df = runner.run(e, P, 0, None).table(e.protocol)
    assert not df.fallen.any()
    df["step_frequency"] = 2.0 * TU / df.stride_period
    out = {}
    for phase, g in df.groupby("phase", sort=False):
        s = np.sort(g.stride.unique())
        out[phase] = {lab: g[g.stride.isin(sel)].groupby("participant")[
            ["step_frequency", "energy_rate"]].mean() for lab, sel in
            (("early", s[50:150]), ("late", s[-100:]), ("first", s[:5]))}
    return out


@pytest.fixture(scope="module")
def delay_runs():
    return {d: _summary(name) for d, name in ((0, "exo-delay-none"), (1, "exo-delay"),
                                              (2, "exo-delay-stride"))}


@pytest.fixture(scope="module")
def metronome_runs():
    return {"high": _summary("exo-metronome"), "low": _summary("exo-metronome-low-noise"),
            "high-down": _summary("exo-metronome-down-first"),
            # the control: the same walkers and exoskeleton, the metronome ignored
            "low-control": _summary("exo-metronome-low-noise", **{"metronome.gain": 0.0})}


def _change(run, phase, col, a="early", b="late"):
    """Median over participants of the change of ``col`` from window a to window b."""
    return float((run[phase][b][col] - run[phase][a][col]).median())


def _after_experience(run, col):
    """Median change from the end of first exposure to the end of re-exposure."""
    return float((run["re-exposure"]["late"][col] - run["adaptation"]["late"][col]).median())


@pytest.mark.slow
def test_no_delay_learning_moves_toward_the_new_optimum(delay_runs):
    run = delay_runs[0]
    assert _change(run, "adaptation", "step_frequency") > 0.003   # toward 0.65 from 0.586
    assert _change(run, "adaptation", "energy_rate") < -0.0003    # energy falls


@pytest.mark.slow
def test_delay_of_a_stride_degrades_learning(delay_runs):
    """A delay of two steps (one stride) degrades learning; one step does not (the
    stride's other step is still credited to the same controller): docs/beyond/exo.md."""
    c = {d: _change(r, "adaptation", "step_frequency") for d, r in delay_runs.items()}
    e = {d: _change(r, "adaptation", "energy_rate") for d, r in delay_runs.items()}
    assert c[2] < 0.75 * c[0] and e[2] > 0.75 * e[0]
    assert abs(c[1] - c[0]) < 0.1 * c[0]   # the claim fails for a delay of one step


@pytest.mark.slow
def test_high_noise_walker_does_not_adapt_on_first_exposure(metronome_runs):
    high = _change(metronome_runs["high"], "adaptation", "step_frequency")
    low = _change(metronome_runs["low"], "adaptation", "step_frequency")
    assert low > 0.001                   # spontaneous adaptation at low noise
    assert high < 0.4 * low              # little or none at high noise


@pytest.mark.slow
def test_broad_experience_speeds_up_the_low_noise_learner(metronome_runs):
    """Over the re-exposure phase (600 s, the same strides in both runs) the walker after
    the metronome sweep moves its step frequency toward the optimum (0.65) and lowers its
    energy faster than the control, which walked the same time with the exoskeleton and
    no metronome; it ends nearer the optimum."""
    low, ctl = metronome_runs["low"], metronome_runs["low-control"]
    f, f0 = (_change(r, "re-exposure", "step_frequency") for r in (low, ctl))
    e, e0 = (_change(r, "re-exposure", "energy_rate") for r in (low, ctl))
    assert f > 2 * f0 > 0 and e < e0 < 0
    end = lambda r: float(r["re-exposure"]["late"]["step_frequency"].median())  # noqa: E731
    assert end(low) > end(ctl)


@pytest.mark.slow
def test_high_noise_after_experience_follows_the_sweep_end(metronome_runs):
    """The non-learner's re-exposure frequency moves toward the optimum only when the sweep
    ended coming from the lower-cost side (the claim holds for one sweep direction only:
    the noisy memory stores the recent controllers, not the cheaper ones)."""
    up = _after_experience(metronome_runs["high"], "step_frequency")
    down = _after_experience(metronome_runs["high-down"], "step_frequency")
    assert down > 0.005 and _after_experience(metronome_runs["high-down"], "energy_rate") < 0
    assert up < 0.0
