"""Parameter sweeps: a grid (or list of points) of traced parameters as vmapped chunks.

A sweep spec (TOML; shipped ones are in ``sweeps/``)::

    experiment = "classic-split-belt"   # or a TOML experiment file, relative to the spec
    participants = 8          # per grid point
    seed = 0
    strides = 3950            # optional (default: the experiment's)
    record_every = 5          # optional: keep every k-th stride in the table
    memory_budget_mb = 2000   # optional: sizes the chunks of rows
    [grid]                    # the product of these lists ...
    learning_rate = [4e-5, 1.2e-4, 2.4e-4]
    # ... or a list of points:  [[point]]  learning_rate = 1e-4  memory_rate = 0.02
    # "vary.learning_rate" = [0, 0.25]  # a grid of distributions: a number is a
    #                           # log-normal CV (0: none), or text "truncnormal:10%"
    [vary]                    # optional: per-participant distributions at every point
    learning_rate = "lognormal:0.25"      # (locad_jax.workflows.variability)
    output = "summary"        # optional: one row per (point, participant) instead of
    summary_strides = 100     #   per stride: means over the last strides (SUMMARY_DOC)

A grid (or a point) may also name ``experiment``: a list of experiments, one axis of the
grid (for example the follow-up's three speed differences); they must share their
components, strides, leg length and phase timing (their belt speeds and settings differ).

Every (point, participant) pair is one row of a population; rows run in
chunks sized to the memory budget. A chunk is a self-contained unit of work
(rows, their keys and parameters are known from the spec alone), written as
``strides/part-NNNNN.parquet`` atomically, so an interrupted sweep resumes
where it stopped, and chunks run anywhere: :func:`run_chunk` is the task a
Dask cluster runs (``run_sweep(..., client=...)``, :mod:`locad_jax.workflows.cluster`).
Participant j uses the same key at every grid point (common random numbers),
so the same seed gives the same numbers, bitwise, at any chunk size (every
chunk runs as the runner's blocks: :mod:`locad_jax.workflows.blocks`).
"""

import hashlib
import itertools
import json
import os
import time

import jax
import numpy as np
import pandas as pd

from .. import __version__
from ..model.config import Config, check_selected
from ..model.params import broadcast, flat_params, replace_params, specs, validate_params
from ..model.schedule import BeltSchedule
from ..numerics import programs
from ..population import streams
from ..population.streams import participant_keys
from . import experiments, protocols, runner, variability as va, writing
from .blocks import LARGE_ROWS
from .table import TABLE_RECORDS, column_metadata

#: Sweepable names: every scalar traced parameter, plus the belt-noise size (m/s).
SWEEPABLE = tuple(n for n, leaf in specs().items() if leaf.spec.shape == ()) + ("belt_noise_sd",)
SPEC_KEYS = {"experiment", "participants", "seed", "strides", "record_every",
             "memory_budget_mb", "grid", "point", "name", "description", "vary", "output",
             "summary_strides"}
#: What ``output = "summary"`` writes per (point, participant) row.
SUMMARY_DOC = ("fallen (bool: it fell), fall_stride (-1: none), and per numeric column of the "
               "table its mean over the run's last summary_strides strides (NaN for a walker "
               "that fell)")
#: Prefix of a grid key that sets a per-participant distribution (``vary.learning_rate``).
VARY = "vary."


def load_spec(path, vary: dict | None = None, population: dict | None = None) -> dict:
    """Read and validate a sweep spec; returns it with ``points`` (list of dicts).

    Every point's values are checked against the parameter tree here, before
    anything runs or is written (ValueError: one line naming the file).
    ``vary`` ({name: distribution text}, the command's ``--vary``) is merged
    into the spec's ``[vary]`` table (so into its fingerprint: a resume needs
    the same ``--vary``); ``population`` (``participants``, ``seed``,
    ``strides``: the command's options, None where not given) replaces the
    spec's values, likewise.
    """
    spec = experiments.read_toml(path)
    spec.update({k: v for k, v in (population or {}).items() if v is not None})
    if vary:   # the command's --vary: added to (and replacing names of) the spec's [vary]
        spec["vary"] = {**spec.get("vary", {}), **vary}
    unknown = set(spec) - SPEC_KEYS
    if unknown:
        raise ValueError(f"{path}: unknown key {sorted(unknown)[0]!r}; known: {sorted(SPEC_KEYS)}")
    if "experiment" not in spec:
        raise ValueError(f"{path}: missing 'experiment'" + (
            " (a claims grid? run it with `locad claims --grid`)" if "claims" in str(path)
            else ""))
    spec_dir = os.path.dirname(os.path.abspath(path))
    exp = experiments.find(spec["experiment"], spec_dir)
    if ("grid" in spec) == ("point" in spec):
        raise ValueError(f"{path}: give exactly one of [grid] or [[point]]")
    if "grid" in spec:
        names = list(spec["grid"])
        lists = [spec["grid"][k] if isinstance(spec["grid"][k], list) else [spec["grid"][k]]
                 for k in names]
        points = [dict(zip(names, combo)) for combo in itertools.product(*lists)]
        # every value checked once, the other axes at their first (the checks are per
        # parameter and per experiment: a product's every point is then valid)
        checked = [dict(zip(names, [x[0] for x in lists]), **{n: v})
                   for n, x in zip(names, lists) for v in x] if points else []
    else:
        points = checked = [dict(p) for p in spec["point"]]
    if not points:
        raise ValueError(f"{path}: the sweep has no points")
    if not isinstance(spec.get("vary", {}), dict):
        raise ValueError(f"{path}: vary: give a [vary] table of NAME = \"DIST\"")
    try:
        exp = exp.with_vary(spec.get("vary", {}))
    except ValueError as err:
        raise ValueError(f"{path}: [vary] {err}") from None
    for p in checked:
        for k, v in p.items():
            if k.startswith(VARY):
                try:
                    va.check_name(k[len(VARY):], "sweep parameter")
                    va.parse(k[len(VARY):], v)
                except ValueError as err:
                    raise ValueError(f"{path}: {err}") from None
                continue
            if k == "experiment":
                continue
            if k not in SWEEPABLE:
                raise ValueError(f"{path}: unknown sweep parameter {k!r}; "
                                 f"known: {', '.join(SWEEPABLE)}")
            experiments.number(path, f"sweep parameter {k}", v)
        plain = _plain(p)
        pexp = _point_exp(exp, p, spec_dir)
        try:
            validate_params(replace_params(pexp.params(), **plain))
            check_selected(Config(**pexp.config), replace_params(pexp.params(), **plain))
            experiments.validate_vary(pexp, **plain)
        except ValueError as err:
            raise ValueError(f"{path}: sweep point {p}: {err}") from None
        if "belt_noise_sd" in p:
            if exp.protocol.noise is None:
                raise ValueError(f"{path}: belt_noise_sd: experiment {exp.name!r} has no belt noise")
            experiments.number(path, "sweep parameter belt_noise_sd", p["belt_noise_sd"], minimum=0)
    _check_experiment_axis(path, exp, points, spec_dir)
    if spec.get("output", "strides") not in ("strides", "summary"):
        raise ValueError(f"{path}: output {spec['output']!r}: must be \"strides\" or "
                         "\"summary\"")
    num = experiments.number
    if "summary_strides" in spec:
        spec["summary_strides"] = num(path, "summary_strides", spec["summary_strides"], True, 1)
    spec = dict(spec, points=points,
                participants=num(path, "participants", spec.get("participants", 8), True, 1),
                seed=num(path, "seed", spec.get("seed", 0), True, 0),
                record_every=num(path, "record_every", spec.get("record_every", 1), True, 1),
                memory_budget_mb=num(path, "memory_budget_mb",
                                     spec.get("memory_budget_mb", MEMORY_BUDGET_MB),
                                     minimum=1))
    if "strides" in spec:
        spec["strides"] = num(path, "strides", spec["strides"], True, 1)
    return spec


def _fingerprint(spec) -> str:
    keep = {k: v for k, v in spec.items() if k not in ("memory_budget_mb", "name", "description")}
    return hashlib.sha256(json.dumps(keep, sort_keys=True, default=str).encode()).hexdigest()[:16]


#: Default memory budget of a sweep's chunk (MB): by :func:`rows_per_chunk`'s estimate it
#: holds two devices' large blocks of the classic protocol's 3,950 strides (512 rows: a
#: chunk of 256 would run as small blocks on two devices, at a third of the speed).
MEMORY_BUDGET_MB = 2000


def rows_per_chunk(n_records: int, budget_mb: float, devices: int = 1) -> int:
    """Rows that fit a memory budget: ~60 floats per recorded stride plus work space,
    twice (an upper bound of the measured peaks: docs/PERFORMANCE.md); a multiple of
    ``devices`` large blocks (:data:`~locad_jax.workflows.blocks.LARGE_ROWS`: one per
    device) when it holds them, else of one."""
    per_row = (n_records * 60 + 4000) * 8 * 2
    n = int(max(1, min(4096, budget_mb * 2**20 // per_row)))
    for m in (devices * LARGE_ROWS, LARGE_ROWS):
        if n >= m:
            return n - n % m
    return n


def _plain(point) -> dict:
    """A point's parameter changes (without ``belt_noise_sd``, which is the protocol's,
    its ``experiment`` and the ``vary.*`` distributions)."""
    return {k: v for k, v in point.items()
            if k not in ("belt_noise_sd", "experiment") and not k.startswith(VARY)}


def _point_exp(exp, point, spec_dir="."):
    """The point's experiment (its ``experiment``, else the spec's: then with the spec's
    experiment's per-participant distributions) with the point's ``vary.*`` ones."""
    if "experiment" in point:
        exp = experiments.find(str(point["experiment"]), spec_dir)._replace(varied=exp.varied)
    return exp.with_vary({k[len(VARY):]: v for k, v in point.items() if k.startswith(VARY)})


#: What the experiments of one grid share (one batch): names and the field of each.
_SHARED = ("components", "strides", "records", "leg length", "phase timing", "phase labels")


def _shared(e) -> tuple:
    """:data:`_SHARED` of experiment ``e``."""
    return (e.config, e.n_strides, e.records, e.protocol.leg_length,
            tuple(np.round(e.protocol.knots()[:, 0], 9)),
            tuple(ph.label for ph in e.protocol.phases))


def _check_experiment_axis(path, exp, points, spec_dir):
    """ValueError naming the file unless the points' experiments share what one batch
    shares (:data:`_SHARED`)."""
    base = _shared(exp)
    for n in dict.fromkeys(str(p["experiment"]) for p in points if "experiment" in p):
        try:
            got = _shared(experiments.find(n, spec_dir))
        except ValueError as err:
            raise ValueError(f"{path}: experiment {n!r}: {err}") from None
        for what, a, b in zip(_SHARED, base, got):
            if a != b:
                raise ValueError(f"{path}: experiment {n!r}: its {what} differ from "
                                 f"{exp.name!r}'s ({b} vs {a}); a grid's experiments share "
                                 "them")


def _varied_names(exp, points, spec_dir=".") -> list:
    """Parameters drawn per participant at any point (each gets a column)."""
    return sorted({n for p in points for n in _point_exp(exp, p, spec_dir).varied_names})


def spec_experiment(spec, spec_dir):
    """The spec's experiment with its ``[vary]`` distributions (``spec_dir``: the spec's folder)."""
    exp = experiments.find(spec["experiment"], spec_dir)
    return exp.with_vary(spec.get("vary", {}))


def _point_params(exp, keys, point, spec_dir="."):
    """Parameters (with the experiment's per-participant draws) and schedule of one point."""
    plain = _plain(point)
    exp = _point_exp(exp, point, spec_dir)
    params, schedule = exp.population(keys, **plain)
    if "belt_noise_sd" in point:
        if exp.protocol.noise is None:
            raise ValueError(f"belt_noise_sd: experiment {exp.name!r} has no belt noise")
        proto = exp.protocol._replace(noise=exp.protocol.noise._replace(
            sd_mps=float(point["belt_noise_sd"])))
        schedule = protocols.schedules(proto, streams.stream_keys(keys, "belt_noise"))
    return params, schedule


def _batch(exp, rows, keys_all, points, spec_dir="."):
    """Stack the rows' parameters and schedules into one population (rows in order).

    Each point's parameters are drawn for all of its participants (``keys_all``) and
    the rows taken from them in numpy: every chunk builds its population from arrays of
    one shape, whatever its rows (no program compiled per group size)."""
    groups = {}
    for g, j in rows:
        groups.setdefault(g, []).append(j)
    parts = []
    for g, js in groups.items():
        params, sched = _point_params(exp, keys_all, points[g], spec_dir)
        params = jax.tree_util.tree_map(lambda x: np.asarray(x)[js],
                                        broadcast(params, len(keys_all)))
        t, v = np.asarray(sched.t), np.asarray(sched.v)
        if t.ndim == 2:
            t, v = t[js], v[js]
        elif "experiment" in points[g]:   # per-row belts
            t, v = (np.broadcast_to(a, (len(js),) + a.shape) for a in (t, v))
        parts.append((js, params, BeltSchedule(t, v)))
    keys = streams.take_keys(keys_all, np.concatenate([js for js, _, _ in parts]))
    params = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *[p for _, p, _ in parts])
    scheds = [s for _, _, s in parts]
    if scheds[0].t.ndim == 1:
        schedule = scheds[0]
    else:
        schedule = BeltSchedule(np.concatenate([s.t for s in scheds]),
                                np.concatenate([s.v for s in scheds]))
    return keys, params, schedule


def _chunks(spec, size):
    """The sweep's rows (point, participant) cut into chunks of ``size`` rows."""
    rows = [(g, j) for g in range(len(spec["points"])) for j in range(spec["participants"])]
    return [rows[i:i + size] for i in range(0, len(rows), size)]


def _part(out, c) -> str:
    return os.path.join(out, "strides", f"part-{c:05d}.parquet")


def _written(out, c, fingerprint):
    """The chunk record stored in chunk ``c``'s part file (None: absent or another sweep's).

    A part file is written atomically with its chunk record in the schema
    metadata, so a part on disk is a finished chunk even when the client that
    asked for it died before noting it in the manifest.
    """
    path = _part(out, c)
    if not os.path.exists(path):
        return None
    import pyarrow.parquet as pq

    meta = (pq.read_schema(path).metadata or {}).get(b"locad.chunk")
    if meta is None:
        return None
    info = json.loads(meta)
    return info if info.get("fingerprint") == fingerprint and info.get("chunk") == c else None


def run_chunk(spec: dict, spec_dir: str, fingerprint: str, c: int, chunk_rows: int, out: str,
              compile_cache_dir: str | None = None, progress: bool = False) -> dict:
    """Simulate chunk ``c`` of a sweep and write ``strides/part-{c:05d}.parquet`` atomically.

    Self-contained: everything comes from the arguments (plain data, sent to a
    worker process or another machine), nothing from the caller's memory. The
    rows, their keys and parameters follow from the spec alone, so the chunk's
    numbers are bitwise the same wherever and however often it runs.

    Args:
      spec: the loaded spec (:func:`load_spec`).
      spec_dir: folder a TOML experiment file in the spec is relative to.
      fingerprint: the sweep's fingerprint; checked against ``spec`` and the
        manifest in ``out`` (a task of another sweep never writes there).
      c: chunk index; chunk_rows: rows per chunk (the manifest's).
      out: the sweep's output folder (shared by every worker).
      compile_cache_dir: JAX's persistent compilation cache for this process.
      progress: a progress bar over the chunk's participant-strides.

    Returns:
      the chunk record ``{"chunk", "fingerprint", "rows", "wall_s", "falls"}``.
    """
    if _fingerprint(spec) != fingerprint:
        raise ValueError(f"chunk {c}: the spec does not match fingerprint {fingerprint}")
    man_path = os.path.join(out, "manifest.json")
    if os.path.exists(man_path):
        with open(man_path) as f:
            if json.load(f).get("fingerprint") != fingerprint:
                raise ValueError(f"{out}: holds a different sweep (fingerprint)")
    if compile_cache_dir:
        jax.config.update("jax_compilation_cache_dir", compile_cache_dir)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        programs.use(os.path.join(os.path.dirname(compile_cache_dir), "programs"))
    t0 = time.perf_counter()
    exp = spec_experiment(spec, spec_dir)
    n_strides = int(spec.get("strides", exp.n_strides))
    points = spec["points"]
    chunk = _chunks(spec, chunk_rows)[c]
    keys_all = participant_keys(spec["seed"], spec["participants"])
    keys, params, schedule = _batch(exp, chunk, keys_all, points, spec_dir)
    record = TABLE_RECORDS + tuple(r for r in exp.records if r not in TABLE_RECORDS)
    res = runner.run_population(keys, params, schedule, n_strides, record,
                                spec["record_every"], config=exp.config, progress=progress)
    df = res.table(exp.protocol)
    row_idx = df["participant"].to_numpy()
    df.insert(0, "point", np.asarray([g for g, _ in chunk])[row_idx])
    df["participant"] = np.asarray([j for _, j in chunk])[row_idx]
    varied = _varied_names(exp, points, spec_dir)
    for name in sorted({k for p in points for k in p}):
        default = _default(exp, name)
        vals = [points[g].get(name, default) for g, _ in chunk]
        if any(isinstance(v, str) for v in vals):   # a distribution's text: all as text
            vals = np.asarray([v if isinstance(v, str) else f"{v:g}" for v in vals], object)
        else:
            vals = np.asarray(vals, float)
        df.insert(1, f"{name}_nominal" if name in varied else name, vals[row_idx])
    if varied:
        df = runner.add_varied_columns(df, params, varied, row_idx)
    if spec.get("output") == "summary":
        grid = [f"{n}_nominal" if n in varied else n for n in {k for p in points for k in p}]
        df = summarise(df, n_strides, spec.get("summary_strides", 100), grid + list(varied))
    info = {"chunk": c, "fingerprint": fingerprint, "rows": len(chunk),
            "wall_s": time.perf_counter() - t0, "falls": int(res.fallen.sum())}
    writing.write_parquet(df, _part(out, c), column_metadata(df.columns, varied),
                          metadata={"locad.chunk": json.dumps(info)})
    return info


def run_sweep(spec_path, out: str, progress: bool = True, chunk_rows: int | None = None,
              client=None, compile_cache_dir: str | None = None, vary: dict | None = None,
              population: dict | None = None):
    """Run (or resume) a sweep; returns the path of its Parquet dataset.

    Args:
      spec_path: TOML sweep spec.
      out: output folder (``manifest.json``, ``strides/part-*.parquet``).
      progress: progress bar over chunks.
      chunk_rows: rows per chunk (>= 1; default: from the memory budget). The
        numbers do not depend on it (bitwise).
      client: a ``dask.distributed.Client``: the missing chunks run as its
        tasks (:func:`run_chunk`), on its workers; None: here, one by one.
        ``out`` must then be a folder every worker can write.
      compile_cache_dir: JAX's persistent compilation cache for the workers.
      vary: per-participant distributions added to the spec's ``[vary]``
        (:func:`load_spec`).
      population: ``participants``, ``seed``, ``strides`` replacing the spec's
        (:func:`load_spec`).
    """
    if chunk_rows is not None and (isinstance(chunk_rows, bool) or not isinstance(chunk_rows, int)
                                   or chunk_rows < 1):
        raise ValueError(f"chunk_rows={chunk_rows!r}: must be an integer >= 1")
    spec = load_spec(spec_path, vary, population)
    spec_dir = os.path.dirname(os.path.abspath(spec_path))
    exp = spec_experiment(spec, spec_dir)
    n_strides = int(spec.get("strides", exp.n_strides))
    P, points = spec["participants"], spec["points"]
    n_rec = -(-n_strides // spec["record_every"])
    size = chunk_rows or rows_per_chunk(n_rec, spec["memory_budget_mb"],
                                        jax.local_device_count() if client is None else 1)
    fp = _fingerprint(spec)
    os.makedirs(os.path.join(out, "strides"), exist_ok=True)
    man_path = os.path.join(out, "manifest.json")
    manifest = {"fingerprint": fp, "chunks": {}}
    if os.path.exists(man_path):
        with open(man_path) as f:
            old = json.load(f)
        if old.get("fingerprint") != fp:
            raise ValueError(f"{out}: holds a different sweep (spec changed); use a new --out")
        manifest = old
    if manifest.get("chunk_rows") not in (None, size):
        size = manifest["chunk_rows"]   # resume with the chunking already on disk
    chunks = _chunks(spec, size)
    manifest.update({
        "spec": {k: v for k, v in spec.items() if k != "points"}, "points": points,
        "experiment": exp.name, "participants": P, "strides": n_strides, "chunk_rows": size,
        "n_chunks": len(chunks), "version": __version__, "fingerprint": fp,
        "columns_grid": sorted({k for p in points for k in p}),
        "columns_varied": _varied_names(exp, points, spec_dir),
    })
    todo = []
    for c in range(len(chunks)):
        if str(c) in manifest["chunks"] and os.path.exists(_part(out, c)):
            continue
        info = _written(out, c, fp)   # finished, but its client died before noting it
        if info is not None:
            manifest["chunks"][str(c)] = _note(info)
        else:
            todo.append(c)
    writing.write_json(manifest, man_path)
    from tqdm import tqdm

    def done(info):
        manifest["chunks"][str(info["chunk"])] = _note(info)
        writing.write_json(manifest, man_path)

    with tqdm(total=len(chunks), initial=len(chunks) - len(todo), unit="chunk",
              disable=not progress) as bar:
        if client is None:
            for c in todo:
                done(run_chunk(spec, spec_dir, fp, c, size, out, progress=progress))
                bar.update()
        else:
            from .cluster import run_tasks

            for info in run_tasks(client, run_chunk, [
                    (spec, spec_dir, fp, c, size, out, compile_cache_dir) for c in todo],
                    [f"locad-chunk-{fp}-{c:05d}" for c in todo]):
                done(info)
                bar.update()
    writing.write_json(manifest, man_path)
    return os.path.join(out, "strides")


def summarise(df, n_strides: int, last: int, keep=()):
    """One row per (point, participant) of a chunk's table (:data:`SUMMARY_DOC`); the
    ``keep`` columns (the grid's, the per-participant draws) are a row's own values."""
    key = ["point", "participant"]
    fixed = [c for c in df.columns if c not in key and (
        c in keep or not pd.api.types.is_float_dtype(df[c]))]
    g = df.groupby(key, sort=True)
    out = g[[c for c in fixed if c not in ("stride", "fallen", "phase")]].first()
    out["fallen"] = g["fallen"].any()
    first = df[df["fallen"].astype(bool)].groupby(key)["stride"].min()
    out["fall_stride"] = first.reindex(out.index).fillna(-1).astype(np.int64)
    floats = [c for c in df.columns if c not in key and c not in fixed]
    tail = df[df["stride"] >= n_strides - last].groupby(key)[floats].mean()
    out = out.join(tail)
    out.loc[out["fallen"], floats] = np.nan
    return out.reset_index()


def _note(info) -> dict:
    return {k: info[k] for k in ("rows", "wall_s", "falls")}


def _default(exp, name):
    if name == "experiment":
        return exp.name
    if name.startswith(VARY):
        d = exp.varied.get(name[len(VARY):])
        if name == VARY + "learning_rate" and d is None and exp.learning_rate_spread:
            return f"normal spread {exp.learning_rate_spread:g}"
        return "none" if d is None else va.text(d)
    if name == "belt_noise_sd":
        return exp.protocol.noise.sd_mps if exp.protocol.noise else float("nan")
    return float(np.asarray(flat_params(exp.params())[name]))


def load(out: str) -> pd.DataFrame:
    """The sweep's per-stride dataset as one DataFrame."""
    return pd.read_parquet(os.path.join(out, "strides"))


__all__ = ["SUMMARY_DOC", "SWEEPABLE", "load", "load_spec", "run_chunk", "run_sweep",
           "rows_per_chunk", "spec_experiment", "summarise"]
