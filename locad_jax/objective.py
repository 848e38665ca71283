"""The performance objective of a stride (the learner's cost), a registry by name.

An objective (``Config.objective``) is an :class:`Objective`:
``init(params) -> state`` and ``cost(state, outs, params) -> (state, J)``
with the stride's per-step outputs (:class:`locad_jax.walker.StepOut` of
(2,) arrays). The release's is ``J = lambda f_energy + (1 - lambda) 10 f_sym``
with the stride's energy rate and the squared difference of the two steps'
end-of-stance angles; ``energy`` and ``symmetry`` are its two ends.

An objective that needs what was sensed (``Objective.sensed``) is called
``cost(state, outs, params, sensed)`` with a :class:`Sensed`, and may name
the sensing path it needs (``Objective.sensing``, checked by
:class:`locad_jax.config.Config`): ``task_error``
(:mod:`locad_jax.task_error`, Fig. 8b-c) reads the observer's common
belt-speed estimate.
"""

from typing import Callable, NamedTuple

import jax.numpy as jnp

from . import task_error as _te

SYMMETRY_SCALE = 10.0


def energy_rate(step_energy, step_time):
    """Stride-average metabolic rate ``(E1 + E2) / (T1 + T2)`` from (..., 2) arrays."""
    return jnp.sum(step_energy, axis=-1) / jnp.sum(step_time, axis=-1)


def symmetry_cost(theta_end):
    """``f_sym = (theta_e1 - theta_e2)^2`` from (..., 2) end-of-stance angles."""
    return (theta_end[..., 0] - theta_end[..., 1]) ** 2


def stride_cost(step_energy, step_time, theta_end, lambda_energy):
    """``(J, f_energy)`` of the release's objective from per-step (2,) arrays."""
    f_energy = energy_rate(step_energy, step_time)
    return (lambda_energy * f_energy
            + (1.0 - lambda_energy) * SYMMETRY_SCALE * symmetry_cost(theta_end)), f_energy


def sensed(J, z_mult, z_add, params):
    """The cost the learner senses: ``J (1 + s_mult z_mult) + s_add z_add``."""
    return J * (1.0 + params.energy_noise_mult * z_mult) + params.energy_noise_add * z_add


class Sensed(NamedTuple):
    """What a stride sensed, for objectives that need it.

    Attributes:
      midstance: (2, 5) mid-stance states reached by the stride's odd and even steps.
      sensing: the sensing path's state after the stride (``Carry.sensing``).
    """

    midstance: jnp.ndarray
    sensing: tuple


class Objective(NamedTuple):
    """A registered objective (static).

    Attributes:
      name: its ``Config.objective`` name.
      init: ``init(params) -> state``.
      cost: ``cost(state, outs, params[, sensed]) -> (state, J)``.
      sensed: whether ``cost`` takes the stride's :class:`Sensed`.
      sensing: the ``Config.sensing`` path it needs, or None (any).
    """

    name: str
    init: Callable
    cost: Callable
    sensed: bool = False
    sensing: str | None = None


def _stateless(name, fn):
    return Objective(name, lambda params: (), lambda state, outs, params: (state, fn(outs, params)))


#: Registered objectives.
REGISTRY = {o.name: o for o in (
    _stateless("energy_symmetry", lambda o, p: stride_cost(o.energy, o.step_time, o.theta_end,
                                                           p.lambda_energy)[0]),
    _stateless("energy", lambda o, p: energy_rate(o.energy, o.step_time)),
    _stateless("symmetry", lambda o, p: SYMMETRY_SCALE * symmetry_cost(o.theta_end)),
    Objective("task_error", lambda params: (), _te.cost, sensed=True, sensing="observer"),
)}
