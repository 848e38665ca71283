"""Traced parameters: one tree, each field declared with its meaning, unit and range.

:class:`Params` holds every number a sweep or a population may vary
(traced, vmappable); device parameters are groups of it (``exo.magnitude``).
Names come from the tree's paths (:func:`locad_jax.spec.leaves`), so
validation, ``--set``, sweeps, ``run.json`` and ``locad params`` read the
same declarations. Static switches and sizes are in :mod:`locad_jax.config`.
"""

import math
from typing import Annotated, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import constants as C
from . import spec as sp
from .devices import (DelayedExoskeleton, Exoskeleton, FrequencyExoskeleton, NO_EXO,
                      PeriodicExoskeleton)
from .explicit import ExplicitFeedback
from .observer import ObserverParams
from .pacing import Metronome
from .task_error import TaskErrorParams
from .spec import Spec
from .swing import Body

_RATE = "per stride"


class Params(NamedTuple):
    """Traced parameters of one participant (a leading batch axis in a population)."""

    learning_rate: Annotated[float, Spec("gradient-descent rate alpha", "controller units^2 per cost unit", lo=0.0)] = 1.2e-4
    memory_rate: Annotated[float, Spec("rate of movement toward memory alpha_m", _RATE, 0.0, 1.0)] = 0.01
    memory_formation_rate: Annotated[float, Spec("memory-formation rate alpha_f", _RATE, lo=0.0)] = 0.03
    exploration: Annotated[float, Spec("exploration standard deviation sigma", "controller units", lo=0.0)] = 2e-4
    trust_region: Annotated[float, Spec("trust-region radius, as a multiple of sigma sqrt(8)", "", lo=0.0)] = 0.25
    energy_noise_mult: Annotated[float, Spec("multiplicative sensory noise on the cost and the context", "fraction", lo=0.0)] = 1e-4
    energy_noise_add: Annotated[float, Spec("additive sensory noise on the cost", "cost units", lo=0.0)] = 0.0
    velocity_noise: Annotated[float, Spec("sensory noise on the sensed stance speed", "rad per time unit sqrt(L/g)", lo=0.0)] = 0.0
    lambda_energy: Annotated[float, Spec("objective weight of energy (1: energy only, 0: symmetry only)", "", 0.0, 1.0)] = 0.75
    nominal_energy: Annotated[float, Spec("J0, the memory's cost at the anchor context", "cost units")] = C.NOMINAL_ENERGY
    gain_scaling: Annotated[float, Spec("factor on all feedback gains", "", lo=0.0)] = 1.0
    gains: Annotated[np.ndarray, Spec("feedback gains: rows (theta_end, P), columns (d_omega, d_y, d_S, d_vfoot)", "", shape=(2, 4))] = C.GAINS
    cosine_power: Annotated[float, Spec("power of the memory's truncated cosine tuning", "", lo=0.0)] = 10.0
    prediction_error_threshold: Annotated[float, Spec("|residual| of the cost model above which the gradient is zeroed (Config.prediction_error_gate)", "cost units", lo=0.0, finite=False)] = math.inf
    exo: Exoskeleton = NO_EXO
    exo_delayed: DelayedExoskeleton = DelayedExoskeleton()
    exo_periodic: PeriodicExoskeleton = PeriodicExoskeleton()
    body: Body = Body()
    explicit: ExplicitFeedback = ExplicitFeedback()
    observer: ObserverParams = ObserverParams()
    task_error: TaskErrorParams = TaskErrorParams()
    exo_freq: FrequencyExoskeleton = FrequencyExoskeleton()
    metronome: Metronome = Metronome()


def specs(params: Params | None = None) -> dict:
    """``{name: Leaf}`` of every parameter (defaults unless ``params`` is given)."""
    return {leaf.name: leaf for leaf in sp.leaves(Params() if params is None else params)}


def flat_params(params: Params) -> dict:
    """``{name: value}`` with dotted names (``exo.magnitude``)."""
    return {leaf.name: leaf.value for leaf in sp.leaves(params)}


def replace_params(params: Params, **changes) -> Params:
    """Copy of ``params`` with changes by dotted name (pass ``**{"exo.magnitude": 0.2}``)."""
    known = specs()
    for name, value in changes.items():
        if name not in known:
            raise ValueError(f"unknown parameter {name!r}; known: {', '.join(known)}")
        if isinstance(value, (list, tuple)):   # a shaped leaf given as a list (settings, TOML)
            value = np.asarray(value, dtype=np.float64)
        params = sp.replace(params, name, value)
    return params


def validate_params(params: Params, batch: int | None = None) -> None:
    """Check shapes and ranges before any tracing (traced leaves are skipped).

    Args:
      params: parameters; each leaf of its declared shape, or with a leading
        axis of ``batch`` in a population.
      batch: population size, or None for one participant.

    Raises:
      ValueError: naming the field and its allowed range or shape.
    """
    if not isinstance(params, Params):
        raise ValueError(f"params: expected locad_jax.Params, got {type(params).__name__}")
    for leaf in sp.leaves(params):
        if not isinstance(leaf.value, jax.core.Tracer):
            sp.check(leaf, batch)


def as_arrays(params: Params) -> Params:
    """Params with every leaf a float64 array."""
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=jnp.float64), params)


def batch_axes(params: Params) -> Params:
    """vmap axes of a population's params: 0 where a leaf has a leading batch axis."""
    flat, treedef = jax.tree_util.tree_flatten(params)
    axes = [0 if np.ndim(x) > len(leaf.spec.shape) else None
            for x, leaf in zip(flat, sp.leaves(params))]
    return jax.tree_util.tree_unflatten(treedef, axes)


def describe() -> str:
    """Text table of every parameter: name, default, allowed range, shape, unit, meaning."""
    rows = [("name", "default", "range", "shape", "unit", "meaning")]
    for name, leaf in specs().items():
        v = np.asarray(leaf.value)
        default = f"{float(v):g}" if v.ndim == 0 else f"array{v.shape}"
        shape = "()" if not leaf.spec.shape else str(leaf.spec.shape)
        rows.append((name, default, leaf.spec.range_text(), shape, leaf.spec.unit or "dimensionless",
                     leaf.spec.doc))
    widths = [max(len(r[j]) for r in rows) for j in range(5)]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r[:5], widths)) + "  " + r[5]
                     for r in rows)


def broadcast(params: Params, n: int) -> Params:
    """Params of a population of ``n``: every leaf (n,) + its declared shape."""
    flat, treedef = jax.tree_util.tree_flatten(params)
    out = [jnp.broadcast_to(jnp.asarray(x, jnp.float64), (n,) + leaf.spec.shape)
           for x, leaf in zip(flat, sp.leaves(params))]
    return jax.tree_util.tree_unflatten(treedef, out)
