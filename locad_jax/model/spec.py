"""Declarations beside each parameter field: meaning, unit, range and shape.

A parameter tree is made of NamedTuples whose fields are annotated with a
:class:`Spec` (``learning_rate: Annotated[float, Spec(...)] = 1.2e-4``), or of
groups of them (:class:`locad_jax.model.params.Params`).
:func:`specs` walks such a tree and names every leaf by its path
(``exo.magnitude``), so validation, the command line (``--set``,
``locad params``), sweeps and ``run.json`` read one description.
"""

import functools
import typing
from typing import NamedTuple

import numpy as np


class Spec(NamedTuple):
    """What a parameter means and which values it takes.

    Attributes:
      doc: one line.
      unit: unit of the value ("non-dimensional" if none).
      lo, hi: closed range (None: unbounded side).
      shape: shape of one participant's value (``()`` for a scalar).
      finite: whether infinite values are refused.
    """

    doc: str
    unit: str = "non-dimensional"
    lo: float | None = None
    hi: float | None = None
    shape: tuple = ()
    finite: bool = True

    def range_text(self) -> str:
        return f"[{'-inf' if self.lo is None else self.lo}, {'inf' if self.hi is None else self.hi}]"


class Leaf(NamedTuple):
    """A named leaf of a parameter tree: its spec and its value."""

    name: str
    spec: Spec
    value: object


def annotations(cls) -> dict:
    """``{field: Spec or None}`` of a NamedTuple class's fields (None: a parameter group)."""
    return dict(_annotations(cls))


@functools.lru_cache(maxsize=None)
def _annotations(cls) -> tuple:
    hints = typing.get_type_hints(cls, include_extras=True)
    return tuple((field, next((m for m in getattr(hints.get(field), "__metadata__", ())
                               if isinstance(m, Spec)), None)) for field in cls._fields)


def _field_specs(tree) -> dict:
    own = getattr(type(tree), "_field_specs", None)
    return own(tree._fields) if own is not None else annotations(type(tree))


def leaves(tree, prefix: str = "") -> list:
    """Every annotated leaf of ``tree`` as :class:`Leaf`, in field order, with dotted names."""
    out = []
    for field, spec in _field_specs(tree).items():
        value = getattr(tree, field)
        name = prefix + field
        if spec is None:
            if not (isinstance(value, tuple) and hasattr(value, "_fields")):
                raise TypeError(f"{type(tree).__name__}.{field}: needs a Spec or a parameter group")
            out += leaves(value, name + ".")
        else:
            out.append(Leaf(name, spec, value))
    return out


def replace(tree, name: str, value):
    """Copy of ``tree`` with the leaf at dotted ``name`` set to ``value``."""
    head, _, rest = name.partition(".")
    if head not in tree._fields:
        raise KeyError(name)
    if rest:
        return tree._replace(**{head: replace(getattr(tree, head), rest, value)})
    return tree._replace(**{head: value})


def check(leaf: Leaf, batch: int | None = None, where: str = "parameter") -> None:
    """Check a concrete leaf's shape, dtype and range (ValueError naming it)."""
    name, spec = leaf.name, leaf.spec
    arr = np.asarray(leaf.value)
    allowed = [spec.shape] if batch is None else [spec.shape, (batch,) + spec.shape]
    if arr.shape not in allowed:
        want = " or ".join(str(s) for s in allowed)
        raise ValueError(f"{where} {name!r}: expected shape {want}, got {arr.shape}")
    if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
        raise ValueError(f"{where} {name!r}: expected real numbers, got {arr.dtype}")
    rng = spec.range_text()
    if np.any(np.isnan(arr)):
        raise ValueError(f"{where} {name!r}: NaN is not allowed (allowed range {rng})")
    if (spec.lo is not None and np.any(arr < spec.lo)) or (spec.hi is not None and np.any(arr > spec.hi)):
        shown = arr.tolist() if arr.size <= 8 else f"{arr.min()}..{arr.max()}"
        raise ValueError(f"{where} {name!r}={shown} is out of its allowed range {rng}")
    if spec.finite and np.any(np.isinf(arr)):
        raise ValueError(f"{where} {name!r} must be finite (allowed range {rng})")
