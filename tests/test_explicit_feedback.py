"""Explicit feedback on step length asymmetry (paper Fig. 10): the module, its phase
labels, and the paper's claims on small populations (slow)."""

import jax
import numpy as np
import pytest

import locad_jax as lj
from locad_jax.model import constants as C
from locad_jax.workflows import experiments as ex
from locad_jax.model.components import explicit
from locad_jax.workflows import protocols as pr
from locad_jax.analysis import explicit_feedback as ef

import seeds

KEY = jax.random.key(3)
TIED, FAST, SLOW = pr.TIED, pr.FAST, pr.SLOW
#: Tied belts for 10 s, a 10 s ramp to the classic split, feedback on for 10 s, then off.
PROTO = pr.Protocol([pr.Phase(10, TIED, TIED, "baseline"),
                     pr.Phase(10, FAST, SLOW, ex.EXPLICIT_LABEL),
                     pr.Phase(20, FAST, SLOW, "after", ramp_s=0.0)])
SCHEDULE = PROTO.schedule()
N = 46
EXP = ex.Experiment("t", "", "test", "", PROTO, N, {"explicit.gain": 0.3},
                    config={"commands": ("explicit",)})
WITH = lj.Config(n_strides=N, commands=("explicit",))


def _sim(params, config=lj.Config(n_strides=N)):
    return lj.simulate(KEY, params, SCHEDULE, config)


@pytest.fixture(scope="module")
def plain():
    return _sim(lj.Params())


@pytest.fixture(scope="module")
def with_feedback():
    return _sim(EXP.params(), WITH)


def _gain(g):
    return lj.Params(explicit=explicit.ExplicitFeedback(gain=g))


def test_absent_module_is_bitwise_the_release(plain):
    assert lj.Config().commands == ()
    # Selected with gain 0, the module changes no bit either.
    forced = _sim(lj.Params(), WITH)
    for k, v in plain.records.items():
        if k not in ("explicit_on", "explicit_correction"):
            np.testing.assert_array_equal(np.asarray(forced.records[k]), np.asarray(v), err_msg=k)
    assert np.all(np.asarray(forced.records["explicit_correction"]) == 0.0)


def test_learner_sees_the_walked_command_only_as_an_option(with_feedback):
    """``explicit.learner_sees = 1`` (the other reading of the Methods): the learner records
    the corrected command, so its controller departs from the default reading's once the
    module acts, and not before."""
    walked = _sim(EXP.params(**{"explicit.learner_sees": 1.0}), WITH)
    on = np.asarray(with_feedback.records["explicit_on"]) == 1.0
    first = int(np.argmax(on))
    a, b = (np.asarray(r.records["p_good"]) for r in (walked, with_feedback))
    np.testing.assert_array_equal(a[:first + 1], b[:first + 1])
    assert not np.array_equal(a, b)
    np.testing.assert_array_equal(np.asarray(walked.records["p_try"])[:first + 1],
                                  np.asarray(with_feedback.records["p_try"])[:first + 1])


def test_phase_labels_are_the_strides_the_module_acts_on(with_feedback):
    on = np.asarray(with_feedback.records["explicit_on"]) == 1.0
    labels = pr.phase_labels(PROTO, np.asarray(with_feedback.records["t_start"]))
    np.testing.assert_array_equal(on, labels == ex.EXPLICIT_LABEL)
    # 10 s of feedback at ~1 s per stride: 10 strides measured; 5-15 brackets it.
    assert 5 <= on.sum() <= 15 and not on[-10:].any()


def test_learner_records_its_own_command_not_the_correction(plain, with_feedback):
    res = with_feedback
    on = np.asarray(res.records["explicit_on"]) == 1.0
    first = int(np.argmax(on))
    corr = np.asarray(res.records["explicit_correction"])
    assert np.all(corr[~on] == 0.0) and np.all(np.abs(corr[on][:, 0]) > 0)
    np.testing.assert_array_equal(corr[:, 0], -corr[:, 1])
    # Up to the switch-on the runs are the same; from then on the walked angles differ
    # while the learner's record p_try is p_good plus exploration (its own output).
    np.testing.assert_array_equal(np.asarray(res.records["theta_end"])[:first],
                                  np.asarray(plain.records["theta_end"])[:first])
    xi = np.asarray(res.records["p_try"]) - np.asarray(res.records["p_good"])
    xi0 = np.asarray(plain.records["p_try"]) - np.asarray(plain.records["p_good"])
    # p_try - p_good recovers the same noise up to one rounding of p_try (ulp of |p| <= 0.5,
    # 1.1e-16; here 5e-20); the correction (0.047) is 73x the noise (6.5e-4) measured.
    np.testing.assert_allclose(xi, xi0, rtol=0, atol=1e-15)   # exploration only, no correction
    assert np.abs(corr[on]).max() > 10 * np.abs(xi[on]).max()  # the correction is not in it
    th = np.asarray(res.records["theta_end"])
    # Here: 0.039 rad; 1e-3 is 39x below it.
    assert np.abs(th[first:] - np.asarray(plain.records["theta_end"])[first:]).max() > 1e-3


def test_correction_reduces_the_walked_asymmetry():
    """The command's corrected step lengths: odd step longer, even shorter, by gain * a."""
    th = np.array([0.30, 0.34])
    state = explicit.ExplicitState(explicit.asymmetry(th))
    group = explicit.ExplicitFeedback(gain=0.2)
    p = np.array(C.DEFAULT_P)
    p[0], p[3] = th
    p_cmd, corr, on = explicit.command(state, group, p, 1.0)
    a = float(state.sla_prev)
    assert a > 0 and bool(on)
    D0, D1 = 2 * np.sin(np.asarray(p_cmd)[[0, 3]])
    # sin of an arcsin increment: a few roundings on O(0.3) angles (~5 eps); 1e-12 is loose.
    np.testing.assert_allclose([D0, D1], 2 * np.sin(th) + [0.2 * a, -0.2 * a], rtol=1e-12)
    np.testing.assert_array_equal(np.asarray(p_cmd)[[1, 2, 4, 5, 6, 7]], p[[1, 2, 4, 5, 6, 7]])


def test_bad_gain_and_config_are_rejected():
    with pytest.raises(ValueError, match=r"'explicit.gain'=-0.1 is out of .* \[0.0, 1.0\]"):
        lj.params.validate_params(_gain(-0.1))
    with pytest.raises(ValueError, match="params explicit: set .* component 'explicit'.*commands"):
        lj.resolve(lj.Config(), SCHEDULE, _gain(0.2))
    with pytest.raises(ValueError, match="commands=.*unknown component 'yes'"):
        lj.Config(commands=("yes",))


def test_window_derives_from_the_protocol_phases():
    for name in ("explicit-feedback-1", "explicit-feedback-2"):
        e = ex.get(name)
        p = e.params()
        a, b = e.protocol.span(ex.EXPLICIT_LABEL)
        assert (p.explicit.t_on, p.explicit.t_off) == (a, b) and p.explicit.gain > 0
    assert ex.get("explicit-feedback-0").params().explicit == explicit.ExplicitFeedback()
    bad = pr.Protocol([pr.Phase(10, -0.35, -0.35, ex.EXPLICIT_LABEL),
                       pr.Phase(10, -0.35, -0.35, "x"), pr.Phase(10, -0.35, -0.35, ex.EXPLICIT_LABEL)])
    with pytest.raises(ValueError, match="consecutive"):
        bad.span(ex.EXPLICIT_LABEL)
    ramped = pr.Protocol([pr.Phase(10, -0.35, -0.35, ex.EXPLICIT_LABEL),
                          pr.Phase(10, -0.5, -0.25, ex.EXPLICIT_LABEL)])
    with pytest.raises(ValueError, match="ramp_s=0"):
        ramped.span(ex.EXPLICIT_LABEL)


# --- the paper's claims (Fig. 10c-d), at three seeds ---------------------------------------

#: Strides: through 5 min after protocol 2's feedback (about stride 2700).
N_CLAIMS = 2800
PROTOCOLS = ("explicit-feedback-0", "explicit-feedback-1", "explicit-feedback-2")


@pytest.fixture(scope="module")
def populations():
    """{seed: {protocol: table}}: seeds.PER_SEED participants per seed and protocol."""
    runs = {name: seeds.run(ex.get(name), n_strides=N_CLAIMS)[1] for name in PROTOCOLS}
    return {seed: {name: runs[name][seed] for name in PROTOCOLS} for seed in seeds.SEEDS}


@pytest.fixture(scope="module")
def command_line_table(tmp_path_factory):
    """Protocol 1's table as ``locad run`` writes it."""
    import pandas as pd

    from locad_jax import cli

    d = tmp_path_factory.mktemp("ef1")
    assert cli.main(["run", "explicit-feedback-1", "--participants", "4", "--strides",
                     str(N_CLAIMS), "--quiet", "--out", str(d)]) == 0
    return pd.read_parquet(d / "strides.parquet")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["explicit-feedback-1", "explicit-feedback-2"])
def test_table_labels_the_feedback_strides(populations, command_line_table, name):
    for df in (populations[0][name],) + ((command_line_table,) if name.endswith("1") else ()):
        on = df.explicit_correction != 0
        np.testing.assert_array_equal(on.to_numpy(), (df.phase == ex.EXPLICIT_LABEL).to_numpy())
        a, b = ef.window_s(ex.get(name).protocol)
        t = df[df.phase == ex.EXPLICIT_LABEL].time_s
        assert t.min() >= a and t.max() < b and on.groupby(df.participant).sum().min() > 100


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
@pytest.mark.parametrize("name", ["explicit-feedback-1", "explicit-feedback-2"])
def test_nearer_symmetry_while_on(populations, name, seed):
    """The walked asymmetry is nearer symmetry while the module is on (its immediate
    correction; progress is the next test's)."""
    s = ef.summary(populations[seed][name], populations[seed]["explicit-feedback-0"],
                   ex.get(name).protocol).set_index("stretch")
    # Measured (16 participants, docs/beyond/explicit-feedback.md): before -2e-12 and 0 (the
    # same strides up to rounding), first 60 s +0.028 / +0.018, window +0.012 / +0.008;
    # bounds: 1e-3 well above rounding and ~1/3 of the effects.
    assert abs(s.loc["before (last 30 s)", "closer"]) < 1e-3   # the same up to the switch-on
    assert s.loc["on: first 60 s", "closer"] > 0.01
    assert s.loc["on: whole window", "closer"] > 0.003


def _implicit(tables, name):
    return ef.implicit_summary(tables[name], tables["explicit-feedback-0"], ex.get(name).protocol)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="does not hold: while the module is on (gain 0.2) the "
                   "implicit part progresses at 0.73 of protocol 0's rate (protocol 1's belts, "
                   "8 participants; docs/beyond/explicit-feedback.md)")
@pytest.mark.parametrize("seed", seeds.SEEDS)
@pytest.mark.parametrize("name", ["explicit-feedback-1", "explicit-feedback-2"])
def test_faster_progress_toward_symmetry_while_on(populations, name, seed):
    """The paper: faster progress toward symmetry while the module is on. Progress is
    the implicit part's (:func:`explicit_feedback.progress`: the change per stride of
    the asymmetry of the learner's own nominal step lengths), not the module's offset."""
    s = _implicit(populations[seed], name)
    assert s["progress_0"] > 0 and s["progress_with"] > s["progress_0"], s


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="does not hold: at the window's end the implicit "
                   "part is 0.021 behind protocol 0's (gain 0.2, protocol 1, 8 participants, "
                   "paired p = 2e-10; docs/beyond/explicit-feedback.md)")
@pytest.mark.parametrize("seed", seeds.SEEDS)
@pytest.mark.parametrize("name", ["explicit-feedback-1", "explicit-feedback-2"])
def test_without_degrading_implicit_learning(populations, name, seed):
    """The paper: the module acts "without degrading the implicit learner's
    performance": at the window's end the implicit part is not significantly behind
    protocol 0's (the same participants; one-sided paired t-test at 5%)."""
    s = _implicit(populations[seed], name)
    assert s["deficit_p"] >= 0.05, s


@pytest.mark.slow
@pytest.mark.parametrize("seed", seeds.SEEDS)
@pytest.mark.parametrize("name", ["explicit-feedback-1", "explicit-feedback-2"])
def test_gain_is_lost_when_feedback_is_removed(populations, name, seed):
    """The paper: back approximately to where protocol 0 is. The model keeps none of
    the gain; it returns *farther* from symmetry than protocol 0 (the implicit learner
    learned less while the module reduced its cost; docs/beyond/explicit-feedback.md)
    and converges toward protocol 0 afterwards."""
    s = ef.summary(populations[seed][name], populations[seed]["explicit-feedback-0"],
                   ex.get(name).protocol).set_index("stretch")
    # Here: -0.028 / -0.037 (sign claim).
    assert s.loc["off: 30-120 s", "closer"] < 0   # none of the gain retained
    assert abs(s.loc["off: 120-300 s", "closer"]) < abs(s.loc["off: first 30 s", "closer"])
    assert not populations[seed][name].fallen.any()   # all participants walk
