"""Population runs of an experiment, in chunks of strides, with progress.

The library behind ``locad run`` (and sweeps and reports): builds the
population's parameters and schedules from the experiment, runs the scan in
chunks (one compiled program; a chunk continues from the last one's carry)
and returns the per-stride records as numpy arrays. A participant's numbers
are bitwise the same whatever the population size or chunking.
"""

import mmap
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import jax
import numpy as np

from ..model import constants as C
from ..model.config import Config
from ..model.params import Params, broadcast, flat_params
from ..model.records import declared
from ..model.schedule import BeltSchedule
from ..numerics import programs
from ..population.inputs import check_run
from ..population.simulation import init_population_carry, simulate_population
from ..population.streams import participant_keys, take_keys
from .blocks import BLOCK_ROWS, block_index
from .experiments import Experiment
from .table import TABLE_RECORDS, population_table


class PopulationRun(NamedTuple):
    """Result of :func:`run`: records (P, N, ...), stride indices (N,), params, timing.

    ``fall_cause`` (P,) codes of :data:`locad_jax.model.stride.FALL_CAUSES`;
    ``fall_time`` (P,) (sqrt(L/g)) and ``fall_state`` (P, 5) are the time and
    mid-stance state at the start of the stride a participant fell in (its last
    ones otherwise).
    """

    records: dict
    strides: np.ndarray
    params: Params
    fallen: np.ndarray
    fall_stride: np.ndarray
    wall_s: float
    varied: tuple = ()
    fall_cause: np.ndarray | None = None
    fall_time: np.ndarray | None = None
    fall_state: np.ndarray | None = None

    def table(self, protocol=None):
        """The per-stride table (:func:`locad_jax.workflows.table.population_table`) of this run,
        with a column per parameter drawn per participant (``varied``, named after
        the parameter, dotted names kept: ``learning_rate``, ``exo_periodic.phase``)."""
        df = population_table(self.records, self.strides, protocol,
                              C.LEG_LENGTH if protocol is None else protocol.leg_length)
        return add_varied_columns(df, self.params, self.varied)


#: Peak memory of a run (``locad run``: records, table and files) per participant-stride,
#: per participant (carry, a chunk's noise) and fixed (JAX, compiled programs), bytes: upper
#: bounds of the measured peaks (docs/PERFORMANCE.md).
BYTES_PER_PARTICIPANT_STRIDE = 3000
BYTES_PER_PARTICIPANT = 200_000
BYTES_FIXED = 800 * 2**20


def estimate_bytes(participants: int, n_strides: int) -> int:
    """Peak memory (bytes) of running and tabulating ``participants`` x ``n_strides``."""
    return (BYTES_FIXED + participants * BYTES_PER_PARTICIPANT
            + participants * n_strides * BYTES_PER_PARTICIPANT_STRIDE)


def available_bytes() -> int:
    """Memory this machine has available now (``MemAvailable``; else its physical memory)."""
    import os

    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def add_varied_columns(df, params: Params, names, rows=None):
    """``df`` with a column per name: row r's value of that parameter (``params``'s
    leaf, (R,) or scalar), inserted after ``participant``. ``rows`` maps the table's
    ``participant`` to the row of ``params`` (default: the participant index)."""
    flat = flat_params(params)
    idx = df["participant"].to_numpy() if rows is None else rows
    at = list(df.columns).index("participant") + 1
    for name in reversed(sorted(names)):
        v = np.asarray(flat[name], np.float64)
        vals = np.full(len(df), float(v)) if v.ndim == 0 else v[idx]
        if name in df.columns:
            df = df.drop(columns=[name])
        df.insert(at, name, vals)
    return df


#: Most strides per chunk; each chunk is one call per block, and fewer, longer chunks ran
#: faster (docs/PERFORMANCE.md).
CHUNK_STRIDES = 1000


def chunk_size(n: int, multiple: int = 1, target: int = CHUNK_STRIDES) -> int:
    """Strides per chunk: the largest divisor of ``n`` up to ``target`` that is a
    multiple of ``multiple`` (so every chunk has one shape); ``n`` if none is
    large enough."""
    ok = [d for d in range(multiple, min(n, target) + 1, multiple) if n % d == 0]
    return ok[-1] if ok and ok[-1] >= min(n, 50) else n


def host_array(shape: tuple, dtype) -> np.ndarray:
    """An uninitialised numpy array of ``shape`` (rows, strides, ...) in pages of its own (an
    anonymous memory map, ordinary pages), taken from the memory :func:`reserve` faulted in
    while it lasts. Each entry of the trailing axes is one contiguous (rows, strides) plane
    (``a[..., j]`` is C-contiguous), so a table's column of that entry is a view, not a copy.
    numpy marks its large arrays for transparent huge pages; where the kernel must compact
    memory to find one at the first touch (``defrag`` ``madvise``, Linux's default) that
    first touch stalled, a second for a fresh run's records (docs/PERFORMANCE.md)."""
    dtype = np.dtype(dtype)
    shape = tuple(shape)
    planes = (int(np.prod(shape[2:], dtype=np.int64)),) + shape[:2]
    n = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if n == 0 or not hasattr(mmap, "MAP_PRIVATE"):
        flat = np.empty(planes, dtype)
    else:
        flat = None
        with _RESERVED_LOCK:
            future, used, _ = _RESERVED
            if future is not None:
                buf = future.result()
                if used + n <= len(buf):
                    _RESERVED[1] = used + -(-n // 64) * 64
                    flat = np.frombuffer(buf, dtype, n // dtype.itemsize, used)
                else:
                    _RESERVED[:] = [None, 0, 0]    # too small for what is asked: let it go
        if flat is None:
            flat = np.frombuffer(_mapped(n), dtype)
    return np.moveaxis(flat.reshape(planes), 0, -1).reshape(shape)


#: Host memory being faulted in for a run's records (:func:`reserve`):
#: ``[Future of the memory map, bytes handed out, bytes asked for]``.
_RESERVED: list = [None, 0, 0]
_RESERVED_LOCK = threading.Lock()


def _mapped(nbytes: int, touch: bool = False) -> mmap.mmap:
    """``nbytes`` of anonymous memory; ``touch``: every page written once (faulted in)."""
    buf = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    if touch:
        np.frombuffer(buf, np.uint8)[::mmap.PAGESIZE] = 0      # numpy lets go of the GIL
    return buf


def reserve(nbytes: int) -> None:
    """Map ``nbytes`` of host memory and fault its pages in, in a thread of its own, for
    :func:`host_array` to hand out: a fresh process's first touch of its records' memory
    then happens while its program loads, not while the devices compute. Nothing if that
    much is already being reserved."""
    if nbytes <= 0 or not hasattr(mmap, "MAP_PRIVATE"):
        return
    with _RESERVED_LOCK:
        if _RESERVED[0] is not None and _RESERVED[1] == 0 and _RESERVED[2] >= nbytes:
            return
        pool = ThreadPoolExecutor(1)
        _RESERVED[:] = [pool.submit(_mapped, nbytes, True), 0, nbytes]
        pool.shutdown(wait=False)


def release() -> None:
    """Let go of what :func:`reserve` faulted in and no array took."""
    with _RESERVED_LOCK:
        _RESERVED[:] = [None, 0, 0]


def record_bytes(record, rows: int, kept: int) -> int:
    """Host bytes of the records ``record`` (names) of ``rows`` rows x ``kept`` strides."""
    itemsize = np.dtype(jax.dtypes.canonicalize_dtype(np.float64)).itemsize
    specs = declared()
    record = record or ()
    per = sum(int(np.prod(specs[r].shape, dtype=np.int64))
              * (1 if specs[r].dtype == "bool" else itemsize) for r in record if r in specs)
    return rows * kept * per + 64 * len(record)


def prefetch(n_rows: int, n_strides: int, record, record_every: int = 1) -> None:
    """Start, in threads, what a run of ``n_rows`` x ``n_strides`` needs first: the
    population program used last, loaded (:func:`locad_jax.numerics.programs.load_recent`),
    and its records' memory, faulted in (:func:`reserve`). Returns at once."""
    programs.load_recent("population")
    rows = sum(len(ix) for ix in _calls(n_rows))
    reserve(record_bytes(record, rows, -(-n_strides // record_every)))


def _calls(n_rows: int) -> list:
    """The rows of each call of a run of ``n_rows`` rows on this host's devices."""
    return device_groups(block_index(n_rows, jax.local_device_count()))


def copy_rows(dst: np.ndarray, x: jax.Array, row: int, col: int) -> None:
    """Copy ``x`` (R, C, ...) into ``dst[row:row + R, col:col + C]``, shard by shard: each
    shard's buffer read in place (on CPU, no copy), not first gathered into one array."""
    for shard in x.addressable_shards:
        r = shard.index[0].start or 0
        part = np.asarray(shard.data)
        dst[row + r:row + r + part.shape[0], col:col + part.shape[1]] = part


def device_groups(blocks: list) -> list:
    """Blocks run together, one per local device: with D devices, D consecutive blocks of
    one size form one call (the small ones padded with copies of the first small block),
    sharded so that each device holds one block, the shape every block of that size has
    on one device (:func:`locad_jax.population.simulation.row_sharding`). One device:
    the blocks themselves."""
    d = jax.local_device_count()
    if d < 2:
        return blocks
    large = [b for b in blocks if len(b) != BLOCK_ROWS]
    small = [b for b in blocks if len(b) == BLOCK_ROWS]
    small = small + small[:1] * (-len(small) % d)
    return [np.concatenate(g[i:i + d]) for g in (large, small) for i in range(0, len(g), d)]


def restart_clock(bar, desc: str) -> None:
    """Restart a tqdm bar's clock where it stands (its rate and time left then leave
    out what came before: compilation), with a new description."""
    done = bar.n
    bar.reset()
    bar.initial = bar.n = bar.last_print_n = done
    bar.set_description(desc)


def run_population(keys, params: Params, schedule: BeltSchedule, n_strides: int,
                   record=TABLE_RECORDS, record_every: int = 1,
                   progress: bool = False, config: dict | None = None) -> PopulationRun:
    """Simulate a population (one row per key) in blocks of rows and chunks of strides.

    The rows run as blocks (:mod:`~locad_jax.workflows.blocks`: of 256 rows while
    enough remain, then of 16, the last padded with copies of a real row, dropped
    afterwards) and every parameter is given per row, so all populations run through
    the same two compiled programs and a row's numbers are bitwise the same whatever
    the population size or the rows around it. The configuration is resolved once, for every
    chunk.

    Args:
      keys: (P,) participant keys.
      params: parameters, leaves scalar or (P,).
      schedule: one schedule or a batched (P, K) one.
      n_strides: strides to simulate.
      record, record_every: what to keep (see :class:`Config`).
      progress: show a progress bar (participant-strides; "compiling" until
        the first block returns).
      config: further static :class:`Config` changes (an experiment's
        ``config``: the components it selects, switches).
    """
    n_rows = keys.shape[0]
    prefetch(n_rows, n_strides, record, record_every)     # while the rows and carries are made
    try:
        return _run_population(keys, params, schedule, n_strides, record, record_every,
                               progress, config)
    finally:
        release()


def _run_population(keys, params, schedule, n_strides, record, record_every, progress, config):
    from tqdm import tqdm

    n_rows = keys.shape[0]
    chunk = chunk_size(n_strides, record_every)
    static = Config(n_strides=chunk, record=record, record_every=min(record_every, chunk),
                    **dict(config or {}))
    params, schedule, cfg, _ = check_run(params, schedule, static, n_rows)
    # blocks cut in numpy: no program compiled per population size
    per_row = jax.tree_util.tree_map(np.asarray, broadcast(params, n_rows))
    t, v = np.asarray(schedule.t), np.asarray(schedule.v)
    calls = _calls(n_rows)
    blocks = [(take_keys(keys, ix), jax.tree_util.tree_map(lambda x: x[ix], per_row),
               BeltSchedule(t[ix], v[ix]) if t.ndim == 2 else schedule)
              for ix in calls]
    # rows of each call kept (the first n_rows of the calls in order): the progress bar's
    sizes = np.array([len(ix) for ix in calls])
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    real = np.clip(n_rows - starts, 0, sizes)
    carries = [init_population_carry(s, cfg, len(k), params=p) for k, p, s in blocks]
    kept = -(-n_strides // record_every)            # recorded strides (chunks: multiples)
    records, strides, at = None, [], 0
    t0 = time.perf_counter()
    with tqdm(total=n_rows * n_strides, unit=" participant-strides", unit_scale=True,
              desc="compiling", disable=not progress, leave=False) as bar:
        done, pending = 0, []
        while done < n_strides or pending:
            # the next chunk is dispatched before the last one's records are copied into
            # place: the devices compute while the host copies
            running = []
            if done < n_strides:
                step = min(chunk, n_strides - done)
                if step != cfg.n_strides:
                    cfg = cfg.replace(n_strides=step, record_every=min(record_every, step))
                for b, (k, p, s) in enumerate(blocks):
                    res = simulate_population(k, p, s, cfg, carry=carries[b])
                    carries[b] = res.carry
                    running.append((b, res, step))
                done += step
            for b, res, step in pending:
                if records is None:
                    records = {name: host_array((int(sizes.sum()), kept) + v.shape[2:], v.dtype)
                               for name, v in res.records.items()}
                for name, v in res.records.items():
                    copy_rows(records[name], v, starts[b], at)
                bar.update(int(real[b]) * step)
                if b == 0 and at == 0:
                    restart_clock(bar, "simulating")
                if b == len(blocks) - 1:
                    # read on the host: an operation on the device array (res.stride[0])
                    # would queue behind the chunk just dispatched and hold the host
                    strides.append(np.asarray(res.stride)[0])
                    at += len(strides[-1])
            pending = running
    records = {k: v[:n_rows] for k, v in records.items()}
    fallen = np.concatenate([np.asarray(c.fallen) for c in carries])[:n_rows]
    final = {f: np.concatenate([np.asarray(getattr(c, f)) for c in carries])[:n_rows]
             for f in ("fall_stride", "fall_cause", "t", "s")}
    return PopulationRun(records, np.concatenate(strides), params, fallen, final["fall_stride"],
                         time.perf_counter() - t0, fall_cause=final["fall_cause"],
                         fall_time=final["t"], fall_state=final["s"])


def run(exp: Experiment, participants: int, seed: int = 0, n_strides: int | None = None,
        overrides: dict | None = None, progress: bool = False, first: int = 0,
        record=TABLE_RECORDS) -> PopulationRun:
    """Simulate participants ``first .. first + participants - 1`` of ``exp``.

    Participant j's numbers depend only on ``seed`` and j, bitwise, not on the
    population size or chunking.

    Args:
      exp: the experiment.
      participants: population size.
      seed: seed of the participants' keys.
      n_strides: strides (default: the experiment's).
      overrides: parameter changes (``Params`` names); validated.
      progress: show a progress bar.
      first: index of the first participant.
      record: records to keep (the experiment's own ``records`` are added).
    """
    return run_keys(exp, participant_keys(seed, participants, start=first), n_strides,
                    overrides, progress, record)


def run_keys(exp: Experiment, keys, n_strides: int | None = None,
             overrides: dict | None = None, progress: bool = False,
             record=TABLE_RECORDS) -> PopulationRun:
    """:func:`run` for the participants of any keys (P,) (for example several seeds'
    participants in one population); arguments as :func:`run`."""
    record = tuple(record) + tuple(r for r in exp.records if r not in record)
    prefetch(keys.shape[0], n_strides or exp.n_strides, record)   # while the rows are drawn
    params, schedule = exp.population(keys, **(overrides or {}))
    res = run_population(keys, params, schedule, n_strides or exp.n_strides, record,
                         progress=progress, config=exp.config)
    return res._replace(varied=exp.varied_names)
