"""Foot mass (Fig. 2b): is a self-consistent landing possible? (docs/beyond/foot-mass.md,
"Landing time").

The swing model (:mod:`locad_jax.model.components.swing`) lands a heavier foot at the
planned swing time, ``r (D_prev + D_cmd) - D_prev`` ahead of the stance foot, and ends
the stance where the leg reaches that step's angle, which the body reaches at another
time. The self-consistent landing is where the coasting foot meets the leading leg:
the angle ``theta`` at which the foot, lifted off ``D_prev`` behind the stance foot and
coasting at ``r`` times the planned speed ``u = (D_prev + D_cmd) / (T2_prev + T1(theta_cmd))``,
is at ``2 sin theta`` (rigid unit legs) when the body's stance reaches ``theta``::

    F(theta) = (D_prev + 2 sin theta) / (r u) - T2_prev - T1(theta) = 0

(``T1(theta)``: the stance's time from mid-stance to ``theta``). ``python -m
locad_jax.analysis.foot_mass`` prints the roots for a few masses.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from locad_jax.model import constants as C, halfstep, schedule as sch
from locad_jax.model.config import Config, resolve
from locad_jax.model.params import Params
from locad_jax.population.simulation import simulate
from locad_jax.population.streams import participant_keys


class Landing(NamedTuple):
    """The default gait's swing and the self-consistent landing of a heavier foot.

    Attributes:
      theta_cmd: the commanded end-of-stance angle (rad) of the steady tied gait.
      theta_planned: where the swing model lands the foot (rad).
      roots: angles (rad) in (0, 1) where F changes sign, the self-consistent landings
        (the foot overtaken by the leading leg's landing point), ascending.
      lead: the most the default foot is ahead of the landing point during the swing
        (time units: -min F at r = 1).
      mismatch: the swing model's inconsistency, T1(theta_cmd) - T1(theta_planned) (time
        units): how much earlier the leg reaches the planned landing than the foot does.
    """

    theta_cmd: float
    theta_planned: float
    roots: tuple
    lead: float
    mismatch: float


def landing(heavier: float, speed: float = 0.35, grid: int = 200) -> Landing:
    """The landing of a foot ``heavier`` (fraction: 0.1 = 10% above the default 0.05) in
    the default controller's steady tied gait at ``speed`` (sqrt(g L))."""
    schedule = sch.make_schedule([[0.0, -speed, -speed]])
    quiet = Params(exploration=1e-9, learning_rate=0.0, memory_rate=0.0,
                   memory_formation_rate=0.0)
    res = simulate(participant_keys(0, 1)[0], quiet, schedule,
                   Config(n_strides=200, record=("state", "theta_end", "step_time",
                                                 "first_half_time")))
    last = {k: np.asarray(v)[-1] for k, v in res.records.items()}
    theta_cmd, theta_prev = last["theta_end"]
    t2_prev = last["step_time"][1] - last["first_half_time"][1]
    cfg = resolve(Config(n_strides=1), schedule, quiet)

    omega0 = jnp.asarray(last["state"][1])
    times_at = jax.jit(jax.vmap(lambda theta: halfstep.half_step(
        jnp.zeros_like(theta), omega0, jnp.zeros_like(theta), theta, 0, schedule, (), cfg).t))

    def t1(theta):
        return float(times_at(jnp.asarray([theta]))[0])

    d_prev, d_cmd = 2 * np.sin(theta_prev), 2 * np.sin(theta_cmd)
    u = (d_prev + d_cmd) / (t2_prev + t1(theta_cmd))
    r = 1.0 / (1.0 + heavier)
    thetas = np.linspace(0.01, 1.0, grid)
    times = np.asarray(times_at(jnp.asarray(thetas)))
    F = lambda r: (d_prev + 2 * np.sin(thetas)) / (r * u) - t2_prev - times  # noqa: E731
    f = F(r)
    roots = tuple(float(thetas[i]) for i in np.where(np.diff(np.sign(f)) != 0)[0])
    planned = float(np.arcsin(0.5 * (r * (d_prev + d_cmd) - d_prev)))
    return Landing(float(theta_cmd), planned, roots, float(-F(1.0).min()),
                   t1(theta_cmd) - t1(planned))


def main():
    jax.config.update("jax_enable_x64", True)
    for heavier in (0.0, 0.01, 0.02, 0.05, 0.1):
        print(f"foot {heavier:.0%} heavier (m = {C.FOOT_MASS * (1 + heavier):.4f}):",
              landing(heavier), flush=True)


if __name__ == "__main__":
    main()
