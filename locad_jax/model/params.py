"""Traced parameters: one tree, each leaf declared with its meaning, unit and range.

:class:`Params` holds every number a sweep or a population may vary
(traced, vmappable): the release's parameters (:class:`Release`, top-level
names such as ``learning_rate``) and one group per registered component
that has parameters (``exo.magnitude``: the ``exo`` device's group; a
user's component registered with :func:`locad_jax.register` adds its own).
Names come from the tree's paths (:func:`locad_jax.model.spec.leaves`), so
validation, ``--set``, sweeps, ``run.json`` and ``locad params`` read the
same declarations. Static switches and sizes are in :mod:`locad_jax.model.config`.
"""

import math
from typing import Annotated, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import constants as C
from . import registry
from . import spec as sp
from .spec import Spec

_RATE = "per stride"


class Release(NamedTuple):
    """The release's parameters of one participant (top-level names of :class:`Params`)."""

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
    vfoot_nominal: Annotated[float, Spec("nominal stance-belt (foot) speed of the velocity feedback d_vfoot (the release hard-codes -0.35; the follow-up's engine -0.5)", "sqrt(g L)")] = C.VFOOT_NOMINAL


class Params:
    """Traced parameters of one participant (a leading batch axis in a population).

    The fields of :class:`Release`, then the parameter group of every
    registered component (``Params().exo`` is the ``exo`` device's
    :class:`~locad_jax.model.components.devices.exoskeleton.Exoskeleton`),
    in registration order. Construct with keywords (``Params(learning_rate=2e-4,
    exo=Exoskeleton(magnitude=0.2))``); change with :meth:`_replace` or
    :func:`replace_params` by dotted name. A pytree: ``jax.tree_util`` maps
    over its leaves, ``vmap`` takes a Params of axes.
    """

    __slots__ = ("_names", "_values")

    def __init__(self, **values):
        groups = registry.groups()
        names = Release._fields + tuple(groups)
        unknown = [k for k in values if k not in names]
        if unknown:
            raise TypeError(f"Params: unknown field {unknown[0]!r}; fields: {', '.join(names)} "
                            "(a component's group exists once the component is registered)")
        defaults = Release()
        out = [values.get(f, getattr(defaults, f)) for f in Release._fields]
        out += [values[g] if g in values else cls() for g, cls in groups.items()]
        object.__setattr__(self, "_names", names)
        object.__setattr__(self, "_values", tuple(out))

    @classmethod
    def _make(cls, names, values) -> "Params":
        new = object.__new__(cls)
        object.__setattr__(new, "_names", tuple(names))
        object.__setattr__(new, "_values", tuple(values))
        return new

    @property
    def _fields(self) -> tuple:
        return self._names

    def __reduce__(self):
        return Params._make, (self._names, self._values)

    def __getattr__(self, name):
        if name in Params.__slots__:        # not yet set: while unpickling or copying
            raise AttributeError(name)
        try:
            return self._values[self._names.index(name)]
        except ValueError:
            pass
        if name in registry.groups():
            raise AttributeError(f"Params has no group {name!r}: it was made before its "
                                 "component was registered (make it again, or use "
                                 "Params.complete())")
        raise AttributeError(f"Params has no field {name!r}")

    def __setattr__(self, name, value):
        raise AttributeError("Params is immutable: use _replace or replace_params")

    def __iter__(self):
        return iter(self._values)

    def __len__(self):
        return len(self._values)

    def __repr__(self):
        inner = ", ".join(f"{n}={v!r}" for n, v in zip(self._names, self._values))
        return f"Params({inner})"

    def __eq__(self, other):
        return (isinstance(other, Params) and self._names == other._names
                and all(_same(a, b) for a, b in zip(self._values, other._values)))

    __hash__ = None

    def _replace(self, **changes) -> "Params":
        unknown = [k for k in changes if k not in self._names]
        if unknown:
            raise ValueError(f"Params: unknown field {unknown[0]!r}")
        return Params._make(self._names, [changes.get(n, v) for n, v in zip(self._names, self._values)])

    def _asdict(self) -> dict:
        return dict(zip(self._names, self._values))

    def complete(self) -> "Params":
        """These parameters with the group of every registered component (defaults for
        groups registered after this tree was made)."""
        groups = registry.groups()
        missing = [g for g in groups if g not in self._names]
        if not missing:
            return self
        return Params._make(self._names + tuple(missing),
                            self._values + tuple(groups[g]() for g in missing))

    @classmethod
    def _field_specs(cls, names) -> dict:
        """``{field: Spec or None (a group)}`` of the fields ``names``."""
        release = sp.annotations(Release)
        return {n: release.get(n) for n in names}


def _same(a, b) -> bool:
    try:
        return bool(np.array_equal(np.asarray(a), np.asarray(b)))
    except Exception:
        return a == b


jax.tree_util.register_pytree_with_keys(
    Params,
    lambda p: (tuple((jax.tree_util.GetAttrKey(n), v) for n, v in zip(p._names, p._values)),
               p._names),
    lambda names, values: Params._make(names, values),
    lambda p: (p._values, p._names),
)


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
