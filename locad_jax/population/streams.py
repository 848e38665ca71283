"""The random key streams, in one table.

Every random number of a run comes from a participant's key, ``fold_in(key(seed), j)``
for participant j (:func:`participant_keys`), so a participant's numbers depend on the
seed and j alone, not on the population, the chunks or the devices. From a participant's
key:

==================== ================================= =========================================
stream               key                               draws
==================== ================================= =========================================
simulation noise     ``fold_in(key, stride)``          the 14 standard normals of each stride
                                                       (:mod:`locad_jax.model.noise`); strides
                                                       are below ``MAX_STRIDES`` = 1,000,000
learning_rate_spread ``fold_in(key, 1_000_001)``       the release's learning-rate spread (normal)
belt_noise           ``fold_in(key, 1_000_002)``       the protocol's belt-speed noise
uniform              ``fold_in(key, 1_000_003)``,      an experiment's ``varied`` (lo, hi) pairs,
                     j-th pair (j >= 1):               in the order of their names
                     ``fold_in(that key, j)``
distributions        ``fold_in(fold_in(key,            ``--vary``/``[vary]`` distributions
                     1_000_004), crc32(name))``        (:mod:`locad_jax.workflows.variability`)
==================== ================================= =========================================
"""

import jax
import jax.numpy as jnp
import numpy as np

from ..model.config import MAX_STRIDES

#: The streams' fold constants (all above the largest stride index).
STREAMS = {
    "learning_rate_spread": 1_000_001,
    "belt_noise": 1_000_002,
    "uniform": 1_000_003,
    "distributions": 1_000_004,
}
assert min(STREAMS.values()) > MAX_STRIDES


def participant_keys(seed: int, n: int, start: int = 0):
    """Keys of participants ``start .. start + n - 1``: independent of ``n``."""
    base = jax.random.key(seed)
    return jax.vmap(lambda j: jax.random.fold_in(base, j))(jnp.arange(start, start + n))


def take_keys(keys, rows):
    """The keys (P,) at ``rows`` (an index array), taken in numpy: no program is compiled
    for the shapes of ``keys`` and ``rows`` (as indexing the key array would)."""
    data = np.asarray(jax.random.key_data(keys))
    return jax.random.wrap_key_data(data[np.asarray(rows)], impl=jax.random.key_impl(keys))


def stream_key(key, name: str, sub: int | None = None):
    """A participant's key of stream ``name``, or of its sub-stream ``sub`` (see the table)."""
    k = jax.random.fold_in(key, STREAMS[name])
    return k if sub is None else jax.random.fold_in(k, sub)


def stream_keys(keys, name: str, sub: int | None = None):
    """:func:`stream_key` of each of (P,) keys."""
    return jax.vmap(lambda k: stream_key(k, name, sub))(keys)


def uniform_keys(keys, j: int):
    """Keys of the ``j``-th (0-based) uniform ``varied`` pair of an experiment."""
    return stream_keys(keys, "uniform", None if j == 0 else j)
