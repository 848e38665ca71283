"""Population runs of an experiment, in chunks of strides, with progress.

The library behind ``locad run`` (and sweeps and reports): builds the
population's parameters and schedules from the experiment, runs the scan in
chunks (one compiled program; a chunk continues from the last one's carry)
and returns the per-stride records as numpy arrays.
"""

import time
from typing import NamedTuple

import jax
import numpy as np

from . import halfstep
from .experiments import Experiment
from .params import Config, Params, validate_params
from .simulate import init_population_carry, participant_keys, simulate_population
from .table import TABLE_RECORDS


class PopulationRun(NamedTuple):
    """Result of :func:`run`: records (P, N, ...), stride indices (N,), params, timing."""

    records: dict
    strides: np.ndarray
    params: Params
    fallen: np.ndarray
    fall_stride: np.ndarray
    wall_s: float


def chunk_size(n: int, target: int = 500) -> int:
    """Largest divisor of ``n`` up to ``target`` (so every chunk has one shape)."""
    best = max(d for d in range(1, min(n, target) + 1) if n % d == 0)
    return best if best >= min(n, 50) else min(n, target)


def config_for(exp_params: Params, schedule, n: int, record=TABLE_RECORDS, **kw) -> Config:
    """Static configuration with the half-step segments this schedule needs."""
    has_exo = bool(np.any(np.asarray(exp_params.exo.magnitude) != 0))
    quad = halfstep.Quadrature(segments=halfstep.segments_for(schedule, has_exo), exo=has_exo)
    return Config(n_strides=n, quad=quad, record=record, **kw)


def run(exp: Experiment, participants: int, seed: int = 0, n_strides: int | None = None,
        overrides: dict | None = None, progress: bool = False, first: int = 0,
        record=TABLE_RECORDS, params: Params | None = None) -> PopulationRun:
    """Simulate participants ``first .. first + participants - 1`` of ``exp``.

    Args:
      exp: the experiment.
      participants: population size.
      seed: seed of the participants' keys (participant j's numbers depend
        only on seed and j, not on the population size or chunking).
      n_strides: strides (default: the experiment's).
      overrides: parameter changes (``Params`` names); validated.
      progress: show a progress bar.
      first: index of the first participant.
      record: records to keep.
      params: parameters to use instead of the experiment's (batched leaves allowed).
    """
    n = n_strides or exp.n_strides
    keys = participant_keys(seed, participants, start=first)
    exp_params, schedule = exp.population(keys, **(overrides or {}))
    if params is None:
        params = exp_params
    validate_params(params, participants)
    chunk = chunk_size(n)
    cfg = config_for(params, schedule, chunk, record)
    carry = init_population_carry(schedule, cfg, participants)
    recs, strides = [], []
    t0 = time.perf_counter()
    from tqdm import tqdm

    with tqdm(total=n, unit="stride", disable=not progress, leave=False) as bar:
        done = 0
        while done < n:
            step = min(chunk, n - done)
            if step != cfg.n_strides:
                cfg = config_for(params, schedule, step, record)
            res = simulate_population(keys, params, schedule, cfg, carry=carry)
            carry = res.carry
            recs.append(jax.device_get(res.records))
            strides.append(np.asarray(res.stride[0]))
            done += step
            bar.update(step)
    records = {k: np.concatenate([r[k] for r in recs], axis=1) for k in recs[0]}
    return PopulationRun(records, np.concatenate(strides), params, np.asarray(carry.fallen),
                         np.asarray(carry.fall_stride), time.perf_counter() - t0)
