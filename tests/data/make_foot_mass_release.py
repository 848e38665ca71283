"""Writes foot_mass_release.npz: a short learning run computed by the release's walker.

Run with the code of the commit before the swing component (e530dd0) on the path::

    git archive e530dd0 | tar -x -C /tmp/base
    PYTHONPATH=/tmp/base python tests/data/make_foot_mass_release.py

``tests/test_foot_mass.py`` replays the same run with the foot-mass group at
its defaults and asserts equality to rounding (bitwise until the half step's event
location changed its rounding; the run without the group is the bitwise check).
"""

import os

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import locad_jax as lj  # noqa: E402
try:   # the layout of the commit this data comes from (e530dd0)
    from locad_jax import protocols as pr  # noqa: E402
except ImportError:   # today's, when tests/test_foot_mass.py replays the run
    from locad_jax.workflows import protocols as pr  # noqa: E402

N_STRIDES, WINDOW, SEED = 40, 14, 3
FIELDS = ("theta_end", "p_try", "p_good", "J", "state", "memory_M", "memory_e", "step_energy",
          "t_end", "context", "grad")


def schedule():
    """Tied belts for 12 s, then split (a ramp of 3 s): both contexts move, and the walker
    keeps walking past the learner's first fits (stride 14 on; at 0.5 / 0.25 m/s it fell
    at stride 13, before any fit)."""
    return pr.Protocol([pr.Phase(12, -0.35, -0.35, "tied"), pr.Phase(30, -0.45, -0.3, "split")],
                       ramp_s=3.0).schedule()


def run(params):
    res = lj.simulate(jax.random.key(SEED), params, schedule(),
                      lj.Config(n_strides=N_STRIDES, window=WINDOW, record=FIELDS))
    return {k: np.asarray(res.records[k]) for k in FIELDS}


if __name__ == "__main__":
    out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "foot_mass_release.npz")
    np.savez_compressed(out, **run(lj.Params()))
    print("wrote", out)
