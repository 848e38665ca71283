"""The learner's fit from rank-1-updated window moments against the full refit.

The rolling moments (:class:`locad_jax.learner.Window`) replace a pass over
the window at every stride; this checks the gradient they give against the
direct least squares on the same window rows (:func:`learner.fit_and_gradient`)
at every stride of a run through a split, including the nearly collinear
strides just after it (the window then mixes tied and split strides).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from locad_jax import learner, participant_keys, simulate
from locad_jax.config import Config
from locad_jax.protocols import FAST, SLOW, TIED, Phase, Protocol

W = 30


@pytest.fixture(scope="module")
def run():
    proto = Protocol([Phase(40, TIED, TIED, "baseline"), Phase(60, FAST, SLOW, "adaptation")])
    schedule = proto.schedule()
    cfg = Config(n_strides=110, record=("state", "p_try", "J", "grad", "t_start"))
    res = simulate(participant_keys(3, 1)[0], schedule=schedule, config=cfg)
    rec = {k: np.asarray(v) for k, v in res.records.items()}
    t_split = float(np.asarray(schedule.t)[np.argmax(np.asarray(schedule.v)[:, 0] != TIED)])
    return rec, t_split


def _direct_gradients(rec, strides):
    """Gradients of the full refit on the windows of ``strides`` (rows i-W+1 .. i), at once."""
    j = np.asarray(strides)[:, None] + np.arange(-W + 1, 1)[None, :]        # (n, W)
    s, s_next = rec["state"][j], rec["state"][j + 1]
    fit = jax.jit(jax.vmap(lambda x, p, xn, J: learner.fit_and_gradient(x, p, xn, J, True)[0]))
    return np.asarray(fit(s[..., 1:], rec["p_try"][j], s_next[..., 1:], rec["J"][j]))


def test_moments_gradient_matches_full_refit(run):
    rec, t_split = run
    assert not np.any(np.isnan(rec["J"]))
    first_split = int(np.argmax(rec["t_start"] >= t_split))
    assert W < first_split < 60          # the run covers a full tied window and the split
    strides = np.arange(W, 108)
    g_direct = _direct_gradients(rec, strides)
    err = (np.max(np.abs(rec["grad"][strides] - g_direct), axis=1)
           / np.max(np.abs(g_direct), axis=1))
    after = err[(strides >= first_split) & (strides < first_split + W)]
    # Measured 7.8e-7 at worst (in the 30 strides after the split; the full refit itself
    # carries ~cond^2 eps). 1e-5 relative: far below the learner's exploration noise.
    assert after.size == W and max(after) < 1e-5, max(after)
    assert max(err) < 1e-5, max(err)


def test_moments_exact_for_a_window(run):
    """The moments of a fresh window equal those computed from its rows."""
    rows = np.random.default_rng(0).normal(size=(45, learner.ROW)) + 5.0
    st = learner.init(W).window
    for i in range(45):
        st = learner.push(st, jnp.asarray(rows[i]), i % W)
    last = rows[45 - W:]
    d = np.concatenate([last - np.asarray(st.ref), np.ones((W, 1))], axis=1)
    np.testing.assert_allclose(np.asarray(st.moments), d.T @ d, rtol=1e-12, atol=1e-9)
