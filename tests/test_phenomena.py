"""What the paper's figures claim about single runs, on small populations at the
release's settings, at three seeds (slow: full protocols; run by CI)."""

import functools

import numpy as np
import pytest

from locad_jax.analysis import measures as am
from locad_jax.workflows import experiments as ex

import seeds

pytestmark = [pytest.mark.slow, pytest.mark.parametrize("seed", seeds.SEEDS)]
P = 4   # participants per seed


@functools.lru_cache(maxsize=None)
def tables(name):
    """{seed: table} of ``name``, P participants per seed, one population."""
    return seeds.run(ex.get(name), P)[1]


def table(name, seed):
    return tables(name)[seed]


def phase(name, label, seed, col="step_length_asymmetry"):
    return am.phase_matrix(table(name, seed), label, col)[0]


def test_classic_split_belt(seed):
    base = phase("classic-split-belt", "baseline", seed)
    adapt = phase("classic-split-belt", "adaptation", seed)
    post = phase("classic-split-belt", "post-adaptation", seed)
    first = am.initial_transient(adapt)
    # Measured (seeds 0-2, 4 participants): transient -0.158..-0.160, rise 0.19, plateau
    # +0.033, after-effect 0.205, tau 402-413 against 112-123 strides, energy x2.8 at the
    # split then down to 0.45 of its peak; each bound sits well inside its effect.
    assert np.all((first < -0.12) & (first > -0.2))              # about -0.15 right after the split
    assert np.all(am.plateau(adapt) > first + 0.15)               # rises during adaptation
    assert np.all(am.plateau(adapt) > 0.0)                        # ends slightly positive
    assert np.all(am.after_effect(post, base) > 0.1)              # positive after-effect
    tau_adapt = am.time_constant(adapt, skip=10)
    tau_post = am.time_constant(post, skip=10)
    assert np.all(tau_post < tau_adapt)                           # de-adaptation is faster
    e_base = phase("classic-split-belt", "baseline", seed, "energy_rate")
    e_adapt = phase("classic-split-belt", "adaptation", seed, "energy_rate")
    assert np.all(am.initial_transient(e_adapt) > 2 * am.plateau(e_base))   # energy up at the split
    assert np.all(am.plateau(e_adapt) < 0.7 * e_adapt[:, :50].max(axis=1))  # then down


def test_pure_symmetry_converges_to_zero(seed):
    adapt = phase("classic-split-belt-pure-symmetry", "adaptation", seed)
    # Here: transient -0.158, plateau |.| <= 1.5e-4; 0.005 is ~30x above it.
    assert np.all(am.initial_transient(adapt) < -0.12)
    assert np.all(np.abs(am.plateau(adapt)) < 0.005)


def test_no_learning_no_slow_change(seed):
    adapt = phase("no-learning-no-memory", "adaptation", seed)
    post = phase("no-learning-no-memory", "post-adaptation", seed)
    # After the controller's fast transient (first 20 strides) nothing changes slowly.
    # Here: drift <= 4.1e-4 (7x below), post transient |.| <= 3.2e-3 (3x below 0.01).
    assert np.all(np.abs(am.plateau(adapt) - adapt[:, 20:40].mean(axis=1)) < 0.003)
    assert np.all(np.abs(am.initial_transient(post)) < 0.01)      # no after-effect


@pytest.mark.parametrize("name", ["tied-speed-changes", "tied-speed-changes-no-learning"])
def test_tied_speed_changes_fast_frequency_change(name, seed):
    df = table(name, seed)
    base = am.phase_matrix(df, "baseline", "stride_frequency_hz")[0]
    f0 = am.plateau(base, 20)
    for label, sign in [("speed 1", -1), ("speed 3", +1), ("speed 5", +1), ("speed 7", -1)]:
        f = am.phase_matrix(df, label, "stride_frequency_hz")[0]
        # Within a few strides the frequency has made most of its change (the controller).
        fast = f[:, 3:8].mean(axis=1) - f0
        total = am.plateau(f, 20) - f0
        # Here: fast changes >= 0.123 Hz (4x the bound), >= 0.945 of the total (0.8).
        assert np.all(sign * fast > 0.03), label
        assert np.all(np.abs(fast) > 0.8 * np.abs(total)), label


def test_exoskeleton_assistance_versus_resistance(seed):
    out = {}
    for name in ("exo-positive", "exo-negative"):
        m = table(name, seed).groupby("stride")[
            ["time_s", "stride_frequency_hz", "energy_rate"]].median()
        pre = m[(m.time_s > 40) & (m.time_s < 50)].mean()
        end = m.iloc[-20:].mean()
        out[name] = pre, end
    (pp, pe), (np_, ne) = out["exo-positive"], out["exo-negative"]
    # Opposite changes of stride frequency once adapted.
    # Here: -0.029 / +0.037 Hz (3x the bounds); energy x0.80 / x1.46 (bounds 0.9, 1.2).
    assert pe.stride_frequency_hz < pp.stride_frequency_hz - 0.01
    assert ne.stride_frequency_hz > np_.stride_frequency_hz + 0.01
    # Assistance lowers energy below baseline and resistance raises it. (Over the
    # release's 150 strides the learner barely moves energy after the switch-on's
    # fast transient; see the issue notes.)
    assert pe.energy_rate < 0.9 * pp.energy_rate
    assert ne.energy_rate > 1.2 * np_.energy_rate


def test_larger_split_larger_transient_more_positive_asymmetry(seed):
    large = phase("leech-large", "adaptation 1", seed)
    small = phase("leech-small", "adaptation 1", seed)
    # Here: transients 0.074 apart (bound 0.05), plateaus >= 0.019 apart (bound 0.01).
    assert np.all(am.initial_transient(large) < am.initial_transient(small) - 0.05)
    assert np.all(am.plateau(large) > am.plateau(small) + 0.01)
