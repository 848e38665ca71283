"""Claim tests at three seeds: a claim that holds at one seed only shows as a failure.

Participants of the three seeds run together as one population (one compiled program;
a block of 16 rows costs what one row does), so five participants per seed cost what a
population of five does. The claim tests parametrize over :data:`SEEDS` and read
their seed's rows.
"""

import jax.numpy as jnp

from locad_jax.population.streams import participant_keys
from locad_jax.workflows import runner

SEEDS = (0, 1, 2)
#: Participants per seed of a claim test: three seeds fill one block of 16 rows.
PER_SEED = 5


def keys(per_seed=PER_SEED, seeds=SEEDS):
    """(len(seeds) * per_seed,) keys: participants 0 .. per_seed - 1 of each seed, in turn."""
    return jnp.concatenate([participant_keys(s, per_seed) for s in seeds])


def label(df, per_seed=PER_SEED, seeds=SEEDS, offset=0):
    """Add a ``seed`` column to a table of :func:`keys`' rows (starting at row
    ``offset``) and number the participants within their seed; returns {seed: rows}."""
    df = df[(df.participant >= offset) & (df.participant < offset + per_seed * len(seeds))].copy()
    row = df.participant - offset
    df["seed"] = [seeds[i] for i in row // per_seed]
    df["participant"] = row % per_seed
    return {s: g for s, g in df.groupby("seed")}


def run(exp, per_seed=PER_SEED, n_strides=None, overrides=None, record=runner.TABLE_RECORDS,
        seeds=SEEDS):
    """Simulate ``per_seed`` participants of each seed of ``exp`` as one population.

    Returns ``(PopulationRun, {seed: table})``; fails naming the seeds where anyone fell.
    """
    k = keys(per_seed, seeds)
    res = runner.run_keys(exp, k, n_strides, overrides, record=record)
    fell = sorted({seeds[i // per_seed] for i in range(len(k)) if res.fallen[i]})
    assert not fell, f"{exp.name}: participants fell at seeds {fell}"
    return res, label(res.table(exp.protocol), per_seed, seeds)
