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

from .experiments import Experiment
from .config import Config, resolve
from .params import Params, validate_params
from .simulation import init_population_carry, participant_keys, simulate_population
from .table import TABLE_RECORDS


class PopulationRun(NamedTuple):
    """Result of :func:`run`: records (P, N, ...), stride indices (N,), params, timing."""

    records: dict
    strides: np.ndarray
    params: Params
    fallen: np.ndarray
    fall_stride: np.ndarray
    wall_s: float


def chunk_size(n: int, multiple: int = 1, target: int = 500) -> int:
    """Strides per chunk: the largest divisor of ``n`` up to ``target`` that is a
    multiple of ``multiple`` (so every chunk has one shape); ``n`` if none is
    large enough."""
    ok = [d for d in range(multiple, min(n, target) + 1, multiple) if n % d == 0]
    return ok[-1] if ok and ok[-1] >= min(n, 50) else n


def config_for(exp_params: Params, schedule, n: int, record=TABLE_RECORDS, **kw) -> Config:
    """Static configuration with the numerics this schedule and these devices need."""
    return resolve(Config(n_strides=n, record=record, **kw), schedule, exp_params)


def run_population(keys, params: Params, schedule, n_strides: int, record=TABLE_RECORDS,
                   record_every: int = 1, progress: bool = False) -> PopulationRun:
    """Simulate a population (one row per key) in chunks of strides.

    Args:
      keys: (P,) participant keys.
      params: parameters, leaves scalar or (P,).
      schedule: one schedule or a batched (P, K) one.
      n_strides: strides to simulate.
      record, record_every: what to keep (see :class:`Config`).
      progress: show a progress bar.
    """
    n_rows = keys.shape[0]
    validate_params(params, n_rows)
    chunk = chunk_size(n_strides, record_every)
    cfg = config_for(params, schedule, chunk, record, record_every=min(record_every, chunk))
    carry = init_population_carry(schedule, cfg, n_rows, params=params)
    recs, strides = [], []
    t0 = time.perf_counter()
    from tqdm import tqdm

    with tqdm(total=n_strides, unit="stride", disable=not progress, leave=False) as bar:
        done = 0
        while done < n_strides:
            step = min(chunk, n_strides - done)
            if step != cfg.n_strides:
                cfg = config_for(params, schedule, step, record, record_every=min(record_every, step))
            res = simulate_population(keys, params, schedule, cfg, carry=carry)
            carry = res.carry
            recs.append(jax.device_get(res.records))
            strides.append(np.asarray(res.stride[0]))
            done += step
            bar.update(step)
    records = {k: np.concatenate([r[k] for r in recs], axis=1) for k in recs[0]}
    return PopulationRun(records, np.concatenate(strides), params, np.asarray(carry.fallen),
                         np.asarray(carry.fall_stride), time.perf_counter() - t0)


def run(exp: Experiment, participants: int, seed: int = 0, n_strides: int | None = None,
        overrides: dict | None = None, progress: bool = False, first: int = 0,
        record=TABLE_RECORDS) -> PopulationRun:
    """Simulate participants ``first .. first + participants - 1`` of ``exp``.

    Participant j's numbers depend only on ``seed`` and j, not on the
    population size or chunking.

    Args:
      exp: the experiment.
      participants: population size.
      seed: seed of the participants' keys.
      n_strides: strides (default: the experiment's).
      overrides: parameter changes (``Params`` names); validated.
      progress: show a progress bar.
      first: index of the first participant.
      record: records to keep.
    """
    keys = participant_keys(seed, participants, start=first)
    params, schedule = exp.population(keys, **(overrides or {}))
    return run_population(keys, params, schedule, n_strides or exp.n_strides, record,
                          progress=progress)
