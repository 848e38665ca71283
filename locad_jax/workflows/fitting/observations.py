"""Observations as labs record them: curves per stride (long or wide tables, per-leg
step lengths, several conditions), energy time courses, and their alignment to the
experiment's strides (a phase and a stride in it, or a time). Every format error is
one line naming the file, row and column."""

from __future__ import annotations

import os
import re

import numpy as np


#: Fewest valid strides a participant needs in the observed table.
MIN_STRIDES = 10
#: The table's columns that must be present, besides a stride's alignment and the
#: asymmetry (or the step lengths it is made from, :data:`STEP_LENGTHS`).
REQUIRED = ("participant", "step_length_asymmetry")
#: Per-leg step lengths (m) an observed table may give instead of the asymmetry: the fast
#: and slow leg's, or the left and right leg's with the fast leg named (``fast_leg``).
STEP_LENGTHS = (("step_length_fast", "step_length_slow"),
                ("step_length_left", "step_length_right"))

#: Columns of an energy table (one of them): the percent change of the metabolic rate
#: from the onset of a named phase, or the rate itself in the model's units (the table's
#: ``metabolic_rate_calorimetry``, M g^1.5 L^0.5).
ENERGY = ("energy_percent_change", "energy_rate")
#: Convention of the asymmetry made from per-leg lengths (the table's step_length_asymmetry).
SLA_CONVENTION = ("eq. 9: (D_fast - D_slow) / (D_fast + D_slow); a leg's step length is the "
                  "distance between the feet at that leg's heel strike (the model's: the step "
                  "whose foot lands on that leg's belt), fast = the leg on the faster belt")
#: How an observed row names its stride (one of them): the 0-based ``stride`` index; a
#: ``phase`` label of the experiment and ``phase_stride`` (0: the phase's first stride,
#: negative: counted from its end, -1 its last); or ``time_s``, seconds from the
#: protocol's start, matched to the stride under way at that time.
ALIGNMENTS = (("stride",), ("phase", "phase_stride"), ("time_s",))
#: Column added to observations of several conditions: the condition's index.
CONDITION_INDEX = "condition_index"
#: Column added to the observations: each one's row in the file (1-based, header not
#: counted), for messages.
ROW = "source_row"

def load_observed(path, experiment=None, format: str = "long", id_column: str | None = None,
                  count_column: str | None = None, fast_leg: str | None = None):
    """Observed curves from a CSV (or Parquet) file, checked.

    Columns ``participant`` and ``step_length_asymmetry`` are required (or, instead of the
    asymmetry, per-leg step lengths in metres, :data:`STEP_LENGTHS`: ``step_length_fast``
    and ``step_length_slow``, or ``step_length_left`` and ``step_length_right`` with
    ``fast_leg`` "left"/"right" or a ``fast_leg`` column; the asymmetry is made from them
    by :data:`SLA_CONVENTION`), and
    each row's stride: ``stride`` (0-based stride index, as the simulation's
    table) or, with ``experiment`` given, ``phase`` and ``phase_stride``, or
    ``time_s`` (:data:`ALIGNMENTS`, turned into ``stride`` by
    :func:`align`; ``experiment`` may be ``{label: experiment}`` of several conditions, each
    row's by its ``condition``); other columns are kept. ``format="wide"``: one row per
    participant as published datasets lay them out (:func:`from_wide`). Rows whose stride or asymmetry is empty (NaN) are
    ignored. Each participant needs at least :data:`MIN_STRIDES` valid
    strides.

    Returns:
      DataFrame sorted by participant and stride: ``participant`` (as read;
      integral numbers as integers), ``stride`` (int), ``step_length_asymmetry``
      (float), :data:`ROW` (the row in the file) and the others.

    Raises:
      ValueError: naming the file, the column and the problem (missing
        column, non-numeric or non-integer value, duplicated
        (participant, stride), too few strides, no data).
    """
    path = os.fspath(path)
    df = _read_table(path)
    if format == "wide":
        df = from_wide(df, id_column, count_column, path)
    elif format != "long":
        raise ValueError(f"--format {format!r}: must be long or wide")
    return check_observed(df, path, experiment, fast_leg)


def _read_table(path: str):
    """A CSV (or Parquet) file as a DataFrame; ValueError naming the file."""
    import pandas as pd

    try:
        if path.endswith(".parquet"):
            return pd.read_parquet(path)
        return pd.read_csv(path)
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as err:
        raise ValueError(f"{path}: cannot read as a table: {err}") from None


def load_energy(path, experiment, where: str | None = None):
    """An energy time course (a CSV or Parquet file, or a DataFrame), checked.

    Columns: ``participant``, one of :data:`ENERGY` (``energy_percent_change``: percent
    change of the metabolic rate from the onset of a phase named at the fit, or
    ``energy_rate``: the rate in the model's units) and each sample's time: ``time_s``
    (seconds from the protocol's start, as labs sample it, e.g. at 1 Hz), or ``stride``,
    or ``phase`` + ``phase_stride`` (:data:`ALIGNMENTS`). Samples falling in one stride
    are averaged; empty values are skipped; each participant needs :data:`MIN_STRIDES`
    strides with a sample.

    Returns:
      DataFrame ``participant``, ``stride``, ``energy`` (the value), the energy column
      under its own name, ``time_s`` where given (the samples' mean), :data:`ROW` (the
      first sample's row).
    """
    import pandas as pd

    if isinstance(path, pd.DataFrame):
        df, where = path.copy(), where or "energy"
    else:
        where = where or os.fspath(path)
        df = _read_table(os.fspath(path))
    df[ROW] = np.arange(1, len(df) + 1)
    if "participant" not in df.columns:
        raise ValueError(f"{where}: column 'participant' is missing (found: "
                         f"{', '.join(map(str, df.columns[:-1]))})")
    cols = [c for c in ENERGY if c in df.columns]
    if len(cols) != 1:
        raise ValueError(f"{where}: an energy table needs exactly one of the columns "
                         f"{', '.join(ENERGY)} (found: {', '.join(map(str, df.columns[:-1]))})")
    col = cols[0]
    if "stride" not in df.columns:
        if not any(set(a) <= set(df.columns) for a in ALIGNMENTS[1:]):
            raise ValueError(f"{where}: column 'time_s' is missing (each sample needs its "
                             "time: time_s, or stride, or phase+phase_stride)")
        df = align(df, experiment, where)
    for c in ("stride", col):
        num = pd.to_numeric(df[c], errors="coerce")
        bad = num.isna() & df[c].notna() | ~np.isfinite(num.fillna(0.0))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{where}: column {c!r} has a non-numeric value "
                             f"{plain(df[c].iloc[i])!r} in row {int(df[ROW].iloc[i])}")
        df[c] = num.astype(float)
    df = df[df["stride"].notna() & df[col].notna() & df["participant"].notna()]
    _integers(df, "stride", where, lo=0)
    df = df.assign(stride=df["stride"].astype(np.int64), energy=df[col])
    agg = {"energy": "mean", col: "mean", ROW: "min"}
    if "time_s" in df.columns:
        df = df.assign(time_s=pd.to_numeric(df["time_s"], errors="coerce"))
        agg["time_s"] = "mean"
    out = df.groupby(["participant", "stride"], sort=True, as_index=False).agg(agg)
    counts = out.groupby("participant").size()
    few = counts[counts < MIN_STRIDES]
    if len(few) or out.empty:
        who = f"participant {plain(few.index[0])} has {int(few.iloc[0])}" if len(few) else "no"
        raise ValueError(f"{where}: column {col!r}: {who} strides with a sample, needs at "
                         f"least {MIN_STRIDES}")
    return out


#: Columns of a wide table holding the strides' values: ``stride0``, ``stride1``, ...
WIDE_STRIDE = re.compile(r"^stride(\d+)$")


def from_wide(df, id_column: str | None, count_column: str | None = None,
              where: str = "observed"):
    """A wide table (one row per participant: an id column, condition columns, a count
    column and the step length asymmetry of stride k in column ``stride<k>``,
    blank-padded) as the long table :func:`check_observed` reads. Strides at or beyond
    a row's count (when ``count_column`` is given) and blank cells are dropped; every
    other column is kept on each of the participant's rows. File rows stay the source
    rows of messages."""
    import pandas as pd

    if id_column is None:
        raise ValueError(f"{where}: a wide table needs --id-column (the participant's "
                         f"column; found: {', '.join(map(str, df.columns))})")
    cols = {c: int(m.group(1)) for c in df.columns if (m := WIDE_STRIDE.match(str(c)))}
    for name, col in (("--id-column", id_column), ("--count-column", count_column)):
        if col is not None and col not in df.columns:
            raise ValueError(f"{where}: {name} {col!r} is not a column (found: "
                             f"{', '.join(map(str, df.columns))})")
    if not cols:
        raise ValueError(f"{where}: a wide table needs columns stride0, stride1, ... (found: "
                         f"{', '.join(map(str, df.columns))})")
    count = None
    if count_column is not None:
        count = pd.to_numeric(df[count_column], errors="coerce")
        bad = count.isna() | (count < 0) | (count != np.round(count))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{where}: column {count_column!r} must hold integers >= 0, got "
                             f"{plain(df[count_column].iloc[i])!r} in row {i + 1}")
    df = df.copy()   # one block per dtype (a read wide table is fragmented)
    df = df.assign(participant=df[id_column], _file_row=np.arange(1, len(df) + 1))
    long = df.melt(id_vars=[c for c in df.columns if c not in cols], value_vars=list(cols),
                   var_name="_column", value_name="_value")
    long["stride"] = long["_column"].map(cols)
    used = long["_value"].notna()
    if count is not None:
        used &= long["stride"].to_numpy() < count.to_numpy()[long["_file_row"].to_numpy() - 1]
    long = long[used]
    num = pd.to_numeric(long["_value"], errors="coerce")
    if num.isna().any():
        r = long[num.isna()].sort_values(["_file_row", "stride"]).iloc[0]
        raise ValueError(f"{where}: column {r['_column']!r} has a non-numeric value "
                         f"{r['_value']!r} in row {int(r['_file_row'])}")
    out = long.assign(step_length_asymmetry=num.astype(float)).drop(
        columns=["_column", "_value"])
    if out.empty:
        raise ValueError(f"{where}: column 'stride0': no valid values")
    return out.sort_values(["_file_row", "stride"]).reset_index(drop=True)


def plain(x):
    """A numpy scalar as the Python value (for messages)."""
    return x.item() if hasattr(x, "item") else x


def with_conditions(df, conditions: dict, where: str = "observed"):
    """``df`` with :data:`CONDITION_INDEX`: the index in ``conditions`` (``{label:
    experiment}``) of each row's ``condition`` (compared as text); ValueError naming the
    row of a condition not given."""
    if CONDITION_INDEX in df.columns:
        return df
    labels = list(conditions)
    if "condition" not in df.columns:
        raise ValueError(f"{where}: column 'condition' is missing (several conditions were "
                         f"given: {', '.join(labels)})")
    text = df["condition"].astype(str)
    bad = ~text.isin(labels)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{where}: column 'condition': {plain(df['condition'].iloc[i])!r} in "
                         f"row {int(df[ROW].iloc[i])} is not a condition given (--condition "
                         f"LABEL=EXPERIMENT: {', '.join(labels)})")
    return df.assign(**{CONDITION_INDEX: text.map({k: i for i, k in enumerate(labels)})
                        .astype(np.int64)})


def from_step_lengths(df, where: str = "observed", fast_leg: str | None = None):
    """``df`` with ``step_length_asymmetry`` (and ``step_length_fast``/``_slow``, m) made
    from per-leg step lengths (:data:`STEP_LENGTHS`, :data:`SLA_CONVENTION`); unchanged
    if it has the asymmetry. ValueError naming the column and row of a bad length."""
    import pandas as pd

    if "step_length_asymmetry" in df.columns:
        return df
    cols = set(df.columns)
    if set(STEP_LENGTHS[1]) <= cols and not set(STEP_LENGTHS[0]) <= cols:
        legs = df["fast_leg"] if "fast_leg" in cols and fast_leg is None else \
            pd.Series(fast_leg, index=df.index, dtype=object)
        if legs.isna().all():
            raise ValueError(f"{where}: columns 'step_length_left', 'step_length_right': name "
                             "the leg on the faster belt (--fast-leg left|right, or a column "
                             "'fast_leg')")
        bad = ~legs.isin(["left", "right"])
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{where}: fast leg {plain(legs.iloc[i])!r} in row "
                             f"{int(df[ROW].iloc[i])}: must be left or right")
        left = (legs == "left").to_numpy()
        df = df.assign(step_length_fast=np.where(left, df["step_length_left"],
                                                 df["step_length_right"]),
                       step_length_slow=np.where(left, df["step_length_right"],
                                                 df["step_length_left"]))
    elif not set(STEP_LENGTHS[0]) <= cols:
        raise ValueError(f"{where}: column 'step_length_asymmetry' is missing (or per-leg "
                         "step lengths in metres: step_length_fast + step_length_slow, or "
                         "step_length_left + step_length_right with the fast leg named; "
                         f"found: {', '.join(map(str, df.columns))})")
    for col in STEP_LENGTHS[0]:
        num = pd.to_numeric(df[col], errors="coerce")
        bad = (num.isna() & df[col].notna()) | (num <= 0) | ~np.isfinite(num.fillna(1.0))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{where}: column {col!r} must hold step lengths > 0 (m), got "
                             f"{plain(df[col].iloc[i])!r} in row {int(df[ROW].iloc[i])}")
        df[col] = num.astype(float)
    f, sl = df["step_length_fast"], df["step_length_slow"]
    return df.assign(step_length_asymmetry=(f - sl) / (f + sl))


def check_observed(df, where: str = "observed", experiment=None, fast_leg: str | None = None):
    """The checks and cleaning of :func:`load_observed` on a DataFrame (``where``
    names it in messages)."""
    import pandas as pd

    df = df.copy()
    df[ROW] = (df.pop("_file_row").to_numpy() if "_file_row" in df.columns
               else np.arange(1, len(df) + 1))
    if "participant" in df.columns:
        df = from_step_lengths(df, where, fast_leg)
    if isinstance(experiment, dict):
        df = with_conditions(df, experiment, where)
    missing = [c for c in REQUIRED if c not in df.columns]
    if missing:
        raise ValueError(f"{where}: column {missing[0]!r} is missing (required: "
                         f"{', '.join(REQUIRED)}; found: {', '.join(map(str, df.columns[:-1]))})")
    if "stride" not in df.columns:
        ways = " or ".join("+".join(a) for a in ALIGNMENTS)
        if not any(set(a) <= set(df.columns) for a in ALIGNMENTS[1:]):
            raise ValueError(f"{where}: column 'stride' is missing (each row needs its stride: "
                             f"{ways}; found: {', '.join(map(str, df.columns[:-1]))})")
        if experiment is None:
            raise ValueError(f"{where}: rows aligned by {ways.split(' or ', 1)[1]} need the "
                             "experiment (--experiment) to find their strides")
        if isinstance(experiment, dict):   # each condition's rows by its own experiment
            df = pd.concat([align(df[df[CONDITION_INDEX] == i], e, where)
                            for i, e in enumerate(experiment.values())]).sort_index()
        else:
            df = align(df, experiment, where)
    if df["participant"].isna().any():
        row = int(df[ROW].iloc[np.flatnonzero(df["participant"].isna())[0]])
        raise ValueError(f"{where}: column 'participant' is empty in row {row}")
    ids = df["participant"]
    if ids.dtype.kind == "f" and np.all(ids == np.round(ids)):
        df["participant"] = ids.astype(np.int64)   # 0.0 read from a column with blanks: 0
    for col in ("stride", "step_length_asymmetry"):
        num = pd.to_numeric(df[col], errors="coerce")
        bad = num.isna() & df[col].notna()
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{where}: column {col!r} has a non-numeric value "
                             f"{df[col].iloc[i]!r} in row {int(df[ROW].iloc[i])}")
        df[col] = num.astype(float)
    df = df[df["stride"].notna() & df["step_length_asymmetry"].notna()]
    s = df["stride"].to_numpy()
    bad = (s != np.round(s)) | (s < 0) | ~np.isfinite(s)
    if bad.any():
        i = np.flatnonzero(bad)[0]
        raise ValueError(f"{where}: column 'stride' must hold integers >= 0 (0-based stride "
                         f"index), got {plain(s[i])!r} in row {int(df[ROW].iloc[i])}")
    if not np.isfinite(df["step_length_asymmetry"].to_numpy()).all():
        raise ValueError(f"{where}: column 'step_length_asymmetry' has an infinite value")
    df["stride"] = df["stride"].astype(np.int64)
    key = ["participant", "stride"] + (["condition"] if isinstance(experiment, dict) else [])
    dup = df.duplicated(key)
    if dup.any():
        r = df[dup].iloc[0]
        raise ValueError(f"{where}: columns {', '.join(map(repr, key))}: participant "
                         f"{plain(r['participant'])} has stride {int(r['stride'])} twice "
                         + (f"in condition {plain(r['condition'])} " if len(key) > 2 else "")
                         + f"(row {int(r[ROW])})")
    if df.empty:
        raise ValueError(f"{where}: column 'step_length_asymmetry': no valid rows")
    counts = df.groupby("participant").size()
    few = counts[counts < MIN_STRIDES]
    if len(few):
        raise ValueError(f"{where}: column 'step_length_asymmetry': participant "
                         f"{plain(few.index[0])} has {int(few.iloc[0])} valid strides, needs at "
                         f"least {MIN_STRIDES}")
    return df.sort_values(["participant", "stride"]).reset_index(drop=True)


#: :func:`stride_times` of the experiments seen last, by their :meth:`Experiment.to_dict`.
_TIMES: dict = {}


def stride_times(experiment):
    """``(t_start, t_end, phase)`` (s, s, labels) of the experiment's strides, from one
    participant at the experiment's own parameters (seed 0): the stride timing that
    phase- and time-aligned observations are matched to. Simulated once per experiment
    (the observations, the energy table and the energy's onset all read it)."""
    import json

    from .. import runner

    key = json.dumps(experiment.to_dict(), sort_keys=True, default=str)
    if key not in _TIMES:
        df = runner.run(experiment, 1, 0).table(experiment.protocol)
        t = df["time_s"].to_numpy()
        while len(_TIMES) >= 8:
            _TIMES.pop(next(iter(_TIMES)))
        _TIMES[key] = (t, t + df["stride_period"].to_numpy(), df["phase"].to_numpy())
    return _TIMES[key]


def _integers(df, col, where, lo=None):
    """``df[col]`` as float with NaN kept; ValueError naming the row of a non-integer."""
    import pandas as pd

    num = pd.to_numeric(df[col], errors="coerce")
    bad = (num.isna() & df[col].notna()) | (num.notna() & (num != np.round(num)))
    if lo is not None:
        bad |= num < lo
    if bad.any():
        r = df[bad].iloc[0]
        raise ValueError(f"{where}: column {col!r} must hold integers"
                         + (f" >= {lo}" if lo is not None else "")
                         + f", got {plain(r[col])!r} in row {int(r[ROW])}")
    return num.astype(float)


def align(df, experiment, where: str = "observed", times=None):
    """``df`` with a ``stride`` column from ``phase`` + ``phase_stride`` or ``time_s``
    (:data:`ALIGNMENTS`), matched to the experiment's stride timing (:func:`stride_times`;
    ``times`` to reuse one). Rows with an empty alignment are dropped."""
    import pandas as pd

    t0, t1, labels = stride_times(experiment) if times is None else times
    df = df.copy()
    stride = np.full(len(df), np.nan)
    if {"phase", "phase_stride"} <= set(df.columns):
        k = _integers(df, "phase_stride", where).to_numpy()
        strides_of = {lab: np.flatnonzero(labels == lab) for lab in dict.fromkeys(labels)}
        known = [lab for lab in strides_of if lab != "ramp"]
        for i, (phase, kk) in enumerate(zip(df["phase"], k)):
            if pd.isna(phase) or np.isnan(kk):
                continue
            idx = strides_of.get(phase, ())
            if not len(idx):
                raise ValueError(f"{where}: column 'phase': {phase!r} in row {int(df[ROW].iloc[i])} "
                                 f"is not a phase of experiment {experiment.name!r} (its "
                                 f"phases: {', '.join(map(str, known))})")
            if not -len(idx) <= kk < len(idx):
                raise ValueError(f"{where}: column 'phase_stride': {int(kk)} in row "
                                 f"{int(df[ROW].iloc[i])} is beyond phase {phase!r}, which has "
                                 f"{len(idx)} strides (0 to {len(idx) - 1}, or -{len(idx)} to -1 "
                                 "from its end)")
            stride[i] = idx[int(kk)]
    else:
        ts = pd.to_numeric(df["time_s"], errors="coerce")
        bad = (ts.isna() & df["time_s"].notna()) | (ts < 0) | (ts >= t1[-1])
        if bad.any():
            r = df[bad].iloc[0]
            raise ValueError(f"{where}: column 'time_s': {plain(r['time_s'])!r} in row "
                             f"{int(r[ROW])} is not a time within experiment "
                             f"{experiment.name!r} (0 to {t1[-1]:.1f} s)")
        ok = ts.notna().to_numpy()
        stride[ok] = np.searchsorted(t0, ts.to_numpy()[ok], side="right") - 1
    df["stride"] = stride
    return df


def onset_stride(energy, exp, phase):
    """The stride an ``energy_percent_change`` is relative to: the first of ``phase``
    (-1 for an ``energy_rate``); ValueError naming what is missing."""
    if "energy_percent_change" not in energy.columns:
        if phase is not None:
            raise ValueError(f"--energy-onset {phase!r}: only for energy_percent_change (the "
                             "table gives energy_rate)")
        return -1
    if phase is None:
        raise ValueError("energy_percent_change: name the phase it is relative to "
                         f"(--energy-onset PHASE, a phase of experiment {exp.name!r})")
    _, _, labels = stride_times(exp)
    known = [lab for lab in dict.fromkeys(labels) if lab != "ramp"]
    idx = np.flatnonzero(labels == phase)
    if not len(idx):
        raise ValueError(f"--energy-onset {phase!r}: not a phase of experiment {exp.name!r} "
                         f"(its phases: {', '.join(map(str, known))})")
    return int(idx[0])
