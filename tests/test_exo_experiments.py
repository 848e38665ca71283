"""Step-frequency-dependent exoskeleton, metronome pacing and device delay (Fig. 4e,
Supp. Fig. 7): parameter validation, bitwise defaults, the mechanisms, and the claims
on small populations (slow)."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import locad_jax as lj
from locad_jax.model import constants as C
from locad_jax.workflows import experiments as ex
from locad_jax.model.components import pacing
from locad_jax.model.components.devices import delayed, frequency

import seeds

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
    # ref = 0.5 prev + 0.5 now is 0.5 (prev + now) exactly; the scale is then applied in
    # another order, two roundings apart (2 eps = 4.4e-16); 1e-15 is ~4.5 eps.
    np.testing.assert_allclose(half.start_angle, 0.1 * now / (0.5 * (prev + now)), rtol=1e-15)


def test_frequency_exoskeleton_reads_the_delayed_step():
    """Length sensing (sense 0): the end-of-stance angle of step k - delay."""
    dev = lj.FrequencyExoskeleton(magnitude=0.1, target_frequency=0.6, width=0.05, speed=0.4,
                                  sense=0.0)
    hist = jnp.asarray([0.31, 0.35, 0.29, 0.37])   # theta_e of steps k-1 .. k-4
    now = jnp.asarray(0.33)
    for d, want in ((0.0, 0.33), (1.0, 0.31), (2.0, 0.35), (0.5, 0.32), (1.5, 0.33),
                    (3.0, 0.29), (4.0, 0.37), (3.5, 0.33)):
        got = frequency.reference_angle(dev._replace(delay=d), hist, now)
        # A two-term interpolation against a decimal literal: ~2 eps; 1e-14 is loose.
        np.testing.assert_allclose(got, want, rtol=1e-14)
    state = frequency.FrequencyState(hist, jnp.full((4,), 1.7), jnp.asarray(5.0))
    # Peak assistance where the sensed step frequency is the target.
    th = jnp.arcsin(0.4 / (2 * 0.6))
    # f = target up to ~2 eps, so the Gaussian's exponent is ~1e-28: exactly 1; loose bound.
    np.testing.assert_allclose(frequency.stance(dev, state, th, 6.6).magnitude, 0.1, rtol=1e-12)
    f = frequency.step_frequency(dev, now)
    # The same Gaussian in numpy: f - 0.6 cancels 33-fold, so ~1e-15 relative; 1e-12 loose.
    np.testing.assert_allclose(frequency.stance(dev, state, now, 6.6).magnitude,
                               0.1 * np.exp(-0.5 * ((f - 0.6) / 0.05) ** 2), rtol=1e-12)
    new = frequency.update(state, now, 6.6)
    # Default rtol 1e-7: shifted entries (exact) and 6.6 - 5.0 (one rounding, 2.8e-16).
    np.testing.assert_allclose(new.angles, [0.33, 0.31, 0.35, 0.29])
    np.testing.assert_allclose(new.durations, [1.6, 1.7, 1.7, 1.7])
    assert float(new.last_start) == 6.6


def test_frequency_exoskeleton_times_earlier_steps():
    """Duration sensing (sense 1, the default): 1 / (duration of step k - delay); delay 0 is
    the current step's commanded frequency (no sensor knows a step's duration before it
    ends), the same as length sensing's."""
    dev = lj.FrequencyExoskeleton(magnitude=0.1, target_frequency=0.6, width=0.05, speed=0.4)
    assert dev.sense == 1.0
    # steps k-1 .. k-5 lasted 1.6 (= 6.6 - 5.0), 1.5, 1.8, 2.0, 1.9 time units
    state = frequency.FrequencyState(jnp.full((4,), 0.31), jnp.asarray([1.5, 1.8, 2.0, 1.9]),
                                     jnp.asarray(5.0))
    now = jnp.asarray(0.33)
    f_now = float(frequency.step_frequency(dev, now))
    for d, want in ((0.0, f_now), (1.0, 1 / 1.6), (2.0, 1 / 1.5), (3.0, 1 / 1.8),
                    (4.0, 1 / 2.0), (1.5, 0.5 / 1.6 + 0.5 / 1.5), (0.5, 0.5 * f_now + 0.5 / 1.6)):
        got = frequency.sensed_frequency(dev._replace(delay=d), state, now, 6.6)
        # Reciprocals of a rounded 6.6 - 5.0, a two-term interpolation: a few eps (1e-14: 45).
        np.testing.assert_allclose(got, want, rtol=1e-14)
    # the default controller's gait before the first step: its duration at the assumed speed
    start = frequency.init(dev, jnp.full((8,), 0.3))
    # 1 / (1 / f): two roundings, 2 eps; 1e-14 is loose.
    np.testing.assert_allclose(frequency.sensed_frequency(dev._replace(delay=1.0), start, 0.3,
                                                          0.0),
                               frequency.step_frequency(dev, 0.3), rtol=1e-14)


def test_metronome_beat_sweeps_and_is_silent_outside_its_window():
    m = lj.Params().metronome._replace(gain=0.05, start_time=10.0, end_time=110.0,
                                       center_frequency=0.6, depth=0.1, cycles=2.0)
    t = jnp.asarray([10.0, 22.5, 35.0, 47.5, 110.0])
    # sin at multiples of pi / 2 of a rounded pi is off by ~1e-16; 1e-12 is a loose bound.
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
    # Here: 0.5956 over the first 3 strides (0.0066 from the walker's own 0.589,
    # docs/beyond/exo.md: the metronome acts from the first stride) and 8e-6 off the beat at
    # the end; the bounds are 1.5x and ~1000x those, against the beat's 5% pull.
    assert abs(f[:3].mean() - 0.589) < 0.01
    assert abs(np.median(f[-15:]) / beat - 1.0) < 0.01


# --- the claims on small populations at three seeds (slow) ---------------------------------


@functools.lru_cache(maxsize=None)
def _summary(name, **settings):
    """{seed: {phase: {"early"|"late"|"first": DataFrame}}}: per-participant means of step
    frequency (steps per time unit) and energy rate over windows of each phase."""
    e = ex.get(name)
    if settings:
        e = e._replace(settings={**e.settings, **settings})
    out = {}
    for seed, df in seeds.run(e)[1].items():
        df["step_frequency"] = 2.0 * TU / df.stride_period
        out[seed] = {}
        for phase, g in df.groupby("phase", sort=False):
            s = np.sort(g.stride.unique())
            out[seed][phase] = {lab: g[g.stride.isin(sel)].groupby("participant")[
                ["step_frequency", "energy_rate"]].mean() for lab, sel in
                (("early", s[50:150]), ("late", s[-100:]), ("first", s[:5]))}
    return out


def delay_runs(seed):
    """{delay: summary}: the duration-sensing device (the default) at delays 0, 1, 2."""
    return {d: _summary(name)[seed] for d, name in ((0, "exo-delay-none"), (1, "exo-delay"),
                                                    (2, "exo-delay-stride"))}


def metronome_runs(seed):
    return {"high": _summary("exo-metronome")[seed],
            "low": _summary("exo-metronome-low-noise")[seed],
            "high-down": _summary("exo-metronome-down-first")[seed],
            # the control: the same walkers and exoskeleton, the metronome ignored
            "low-control": _summary("exo-metronome-low-noise", **{"metronome.gain": 0.0})[seed],
            # memory lesioned (never used)
            "high-lesion": _summary("exo-metronome", memory_rate=0.0)[seed],
            "high-down-lesion": _summary("exo-metronome-down-first", memory_rate=0.0)[seed]}


def _change(run, phase, col, a="early", b="late"):
    """Median over participants of the change of ``col`` from window a to window b."""
    return float((run[phase][b][col] - run[phase][a][col]).median())


def _after_experience(run, col):
    """Median change from the end of first exposure to the end of re-exposure."""
    return float((run["re-exposure"]["late"][col] - run["adaptation"]["late"][col]).median())


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
def test_no_delay_learning_moves_toward_the_new_optimum(seed):
    run = delay_runs(seed)[0]
    # Measured (docs/beyond/exo.md, 8 participants, seeds 0-2): +0.0087 and -0.00087;
    # the bounds are about a third of each.
    assert _change(run, "adaptation", "step_frequency") > 0.003   # toward 0.65 from 0.586
    assert _change(run, "adaptation", "energy_rate") < -0.0003    # energy falls


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
def test_delay_degrades_or_stops_learning(seed):
    """The device times earlier steps (sense 1): a delay of one step degrades learning and
    a delay of one stride (two steps) all but stops it (docs/beyond/exo.md)."""
    runs = delay_runs(seed)
    c = {d: _change(r, "adaptation", "step_frequency") for d, r in runs.items()}
    e = {d: _change(r, "adaptation", "energy_rate") for d, r in runs.items()}
    # Here: a one-step delay keeps 76% (frequency) and 75% (energy) of the change, two
    # steps 7% and 4% (docs/beyond/exo.md); the bounds 90% and 25% lie between.
    assert c[1] < 0.9 * c[0] and e[1] > 0.9 * e[0]
    assert abs(c[2]) < 0.25 * c[0] and abs(e[2]) < 0.25 * abs(e[0])


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
def test_length_sensing_device_is_blind_to_a_one_step_delay(seed):
    """The device before version 0.4 (sense 0) reads the previous step's length, which the learner's
    state carries (v_sw): a one-step delay leaves learning as it is."""
    c0 = _change(delay_runs(seed)[0], "adaptation", "step_frequency")
    c1 = _change(_summary("exo-delay", **{"exo_freq.sense": 0.0})[seed], "adaptation",
                 "step_frequency")
    # Here: length sensing at delay 1 keeps 100% (+0.00866 against +0.00868); 5% is
    # well below the 24% the timing device loses.
    assert abs(c1 - c0) < 0.05 * c0


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
def test_high_noise_walker_does_not_adapt_on_first_exposure(seed):
    metronome = metronome_runs(seed)
    high = _change(metronome["high"], "adaptation", "step_frequency")
    low = _change(metronome["low"], "adaptation", "step_frequency")
    # Measured (seed 0, docs/beyond/exo.md): low noise +0.0029, high +0.00017 (6% of low);
    # 0.001 is a third of the low-noise change, 0.4 the criterion (the docs).
    assert low > 0.001                   # spontaneous adaptation at low noise
    assert high < 0.4 * low              # little or none at high noise


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
def test_broad_experience_speeds_up_the_low_noise_learner(seed):
    """Over the re-exposure phase (600 s, the same strides in both runs) the walker after
    the metronome sweep moves its step frequency toward the optimum (0.65) and lowers its
    energy faster than the control, which walked the same time with the exoskeleton and
    no metronome; it ends nearer the optimum."""
    metronome = metronome_runs(seed)
    low, ctl = metronome["low"], metronome["low-control"]
    f, f0 = (_change(r, "re-exposure", "step_frequency") for r in (low, ctl))
    e, e0 = (_change(r, "re-exposure", "energy_rate") for r in (low, ctl))
    # Measured (seed 0): +0.0152 against the control's +0.0027 (5.6x); 2x is well below.
    assert f > 2 * f0 > 0 and e < e0 < 0
    end = lambda r: float(r["re-exposure"]["late"]["step_frequency"].median())  # noqa: E731
    assert end(low) > end(ctl)


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
def test_high_noise_after_experience_follows_the_sweep_end(seed):
    """The non-learner's re-exposure frequency moves toward the optimum only when the sweep
    ended coming from the lower-cost side (the claim holds for one sweep direction only:
    the noisy memory stores the recent controllers, not the cheaper ones)."""
    metronome = metronome_runs(seed)
    up = _after_experience(metronome["high"], "step_frequency")
    down = _after_experience(metronome["high-down"], "step_frequency")
    # Measured (seed 0): down first +0.0145, up first -0.0064; 0.005 is a third of it.
    assert down > 0.005 and _after_experience(metronome["high-down"], "energy_rate") < 0
    assert up < 0.0


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="Fig. 4e's non-learner adapts after broad experience: "
                   "here its re-exposure follows the sweep's last direction, at every noise "
                   "where it does not adapt on first exposure (docs/beyond/exo.md)")
@pytest.mark.parametrize("seed", seeds.SEEDS)
def test_non_learner_adapts_after_broad_experience(seed):
    """The paper's claim: after broad experience the high-noise walker, which did not adapt
    on first exposure, moves toward the optimum, whichever way the sweep went."""
    metronome = metronome_runs(seed)
    for run in ("high", "high-down"):
        # A move toward the optimum a third of the low-noise learner's first exposure (+0.0029);
        # measured -0.0052 up first, hence the strict xfail.
        assert _after_experience(metronome[run], "step_frequency") > 0.001, run
        assert _after_experience(metronome[run], "energy_rate") < 0, run


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
def test_high_noise_after_experience_is_not_memory(seed):
    """With the memory lesioned (memory_rate 0) the high-noise walker ends re-exposure where
    it does with memory: it keeps the controller the metronome left (docs/beyond/exo.md)."""
    metronome = metronome_runs(seed)
    for run in ("high", "high-down"):
        with_memory = _after_experience(metronome[run], "step_frequency")
        lesioned = _after_experience(metronome[f"{run}-lesion"], "step_frequency")
        # Here: memory and lesion agree within 0.0005 at every noise from 0.0003 up
        # (docs/beyond/exo.md); 0.002 is 4x that, far below the 0.0285 memory makes at low noise.
        assert abs(with_memory - lesioned) < 0.002, run
