"""Random draws of the model: five streams of standard normals per stride.

In the release's order: 8 exploration, 1 velocity noise for each of the two
steps, 1 multiplicative and 1 additive energy noise, 2 context noise. They
come from an explicit JAX key (``fold_in(key, stride)``, so a participant's
draws do not depend on the batch or on chunking) or are passed as arrays
(golden replay, common random numbers between conditions).
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..numerics import portable

N_DRAWS = 14


class Noise(NamedTuple):
    """Unscaled standard-normal draws; leading axis strides (N, ...) or none.

    Attributes:
      explore: (..., 8) exploration of p.
      velocity: (..., 2) velocity sensory noise of the odd and even step.
      energy_mult: (...) multiplicative energy noise.
      energy_add: (...) additive energy noise.
      context: (..., 2) context noise.
      extra: (..., k) exploration of the controls the devices add to the learner's
        (``Config.learner_controls``), or None without: a stream of its own, so the
        release's 14 draws are the same with or without it.
    """

    explore: jnp.ndarray
    velocity: jnp.ndarray
    energy_mult: jnp.ndarray
    energy_add: jnp.ndarray
    context: jnp.ndarray
    extra: jnp.ndarray | None = None


#: ``fold_in`` tag of the ``extra`` stream (under the stride's key).
EXTRA_TAG = 1


def from_flat(z) -> Noise:
    """Split (..., 14) draws in the release's order into streams."""
    return Noise(z[..., 0:8], z[..., 8:10], z[..., 10], z[..., 11], z[..., 12:14])


def to_flat(noise: Noise):
    """Inverse of :func:`from_flat`: (..., 14)."""
    return jnp.concatenate([noise.explore, noise.velocity, noise.energy_mult[..., None],
                            noise.energy_add[..., None], noise.context], axis=-1)


def draw(key, stride, n_extra: int = 0) -> Noise:
    """The draws of one stride (0-based index) from a participant's key (``n_extra``:
    static size of the ``extra`` stream, 0: None)."""
    k = jax.random.fold_in(key, stride)
    z = from_flat(portable.normal(k, (N_DRAWS,)))
    if not n_extra:
        return z
    return z._replace(extra=portable.normal(jax.random.fold_in(k, EXTRA_TAG), (n_extra,)))


def draw_many(key, n_strides: int, start: int = 0, n_extra: int = 0) -> Noise:
    """The draws of strides ``start .. start + n_strides - 1``: Noise of (n, ...)."""
    return jax.vmap(lambda i: draw(key, i, n_extra))(jnp.arange(start, start + n_strides))


def validate(noise: Noise, n_strides: int, n_extra: int = 0) -> None:
    """Check the shapes of explicit noise arrays (raises ValueError naming the stream)."""
    want = {"explore": (n_strides, 8), "velocity": (n_strides, 2), "energy_mult": (n_strides,),
            "energy_add": (n_strides,), "context": (n_strides, 2)}
    if n_extra:
        want["extra"] = (n_strides, n_extra)
    elif noise.extra is not None:
        raise ValueError("noise stream 'extra': given, but no selected component adds "
                         "controls to the learner's (leave it None)")
    for name, shape in want.items():
        if getattr(noise, name) is None:
            raise ValueError(f"noise stream {name!r}: missing; expected shape {shape}")
        arr = np.asarray(getattr(noise, name))
        if arr.shape != shape:
            raise ValueError(f"noise stream {name!r}: expected shape {shape}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"noise stream {name!r}: must be finite")
