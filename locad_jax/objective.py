"""The performance objective of a stride (the learner's cost).

``J = lambda f_energy + (1 - lambda) 10 f_sym`` with the stride's energy rate
and the squared difference of the two steps' end-of-stance angles. Other
objectives (kinematic task error, ...) slot in here.
"""

import jax.numpy as jnp

SYMMETRY_SCALE = 10.0


def energy_rate(step_energy, step_time):
    """Stride-average metabolic rate: (E1 + E2) / (T1 + T2)."""
    return jnp.sum(step_energy) / jnp.sum(step_time)


def stride_cost(step_energy, step_time, theta_end, lambda_energy):
    """``(J, f_energy)`` of a stride from per-step (2,) arrays."""
    f_energy = energy_rate(step_energy, step_time)
    f_sym = (theta_end[0] - theta_end[1]) ** 2
    return lambda_energy * f_energy + (1.0 - lambda_energy) * SYMMETRY_SCALE * f_sym, f_energy
