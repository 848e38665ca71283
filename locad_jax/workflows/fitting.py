"""Fitting the model to observed step-length-asymmetry curves (``locad fit``).

Workflow layer (pandas): :func:`load_observed` reads and checks a table of
observed curves, :func:`fit` fits named parameters per participant and for
the group.

Method (also written into ``fit.json``):

* **Model curve.** The population-averaged simulated step length asymmetry
  of ``participants_model`` (K) simulated participants with common random
  numbers: the same K keys (from ``seed``) at every evaluation, so the loss
  is a deterministic, smoother function of the parameters. The asymmetry is
  :func:`locad_jax.workflows.measures.step_length_asymmetry` of the records
  ``theta_end`` and ``v_belt``, the table's ``step_length_asymmetry``
  (tested equal); participants that fell are left out of the average from
  their fall on.
* **Loss.** Mean squared difference between the model curve and the
  observed values at the observed strides: per participant over its own
  strides, for the group over every participant's strides pooled.
* **Optimiser.** Adam (``optax.adam``) in a free space: log for parameters
  bounded below by 0 (``params.specs()``), logit of the scaled value for
  ones bounded on both sides, the value itself otherwise. Every fit unit
  (the group, each participant) and every start runs in one batch; Adam is
  elementwise, so that is exactly independent runs. Multiple starts
  (``starts``: the experiment's values or ``start_values``, and points
  spanning each parameter's range or ``bounds``); the start with the lowest
  loss is kept. A fit that did not converge is flagged (``warnings``; its
  interval is then marked unreliable).
* **Gradient.** Forward mode (``jax.jvp``, one per fitted parameter) through
  :func:`locad_jax.simulate_population_traced`; the loss and its gradient
  are :func:`loss_and_grad`, the one function to replace by another
  gradient (reverse mode, relaxed switches).
* **Intervals.** Bootstrap over participants of the per-participant fits:
  resample participants with replacement, take the mean of their fitted
  values in the free space; the group interval is the group fit shifted by
  that distribution's 2.5 and 97.5 percentiles about its mean (basic
  bootstrap percentiles, transformed back). It needs >= 2 participants.
"""

from __future__ import annotations

import math
import os
import re
import time
from typing import NamedTuple

import numpy as np

from .. import __version__
from ..model import constants as C_
from ..model import schedule as sch_mod
from ..model.config import Config
from ..model.walker import energy_rate
from ..model.params import broadcast, flat_params, replace_params, specs, validate_params
from ..numerics import compiler
from ..population.differentiable import forward_gradients
from ..population.inputs import check_run
from ..population.simulation import simulate_population_traced
from ..population.streams import participant_keys
from . import summary, writing
from .experiments import Experiment, find
from .measures import CALORIMETRY_TAU_S, calorimetry, step_length_asymmetry, step_lengths

#: Fewest valid strides a participant needs in the observed table.
MIN_STRIDES = 10
#: The table's columns that must be present, besides a stride's alignment and the
#: asymmetry (or the step lengths it is made from, :data:`STEP_LENGTHS`).
REQUIRED = ("participant", "step_length_asymmetry")
#: Per-leg step lengths (m) an observed table may give instead of the asymmetry: the fast
#: and slow leg's, or the left and right leg's with the fast leg named (``fast_leg``).
STEP_LENGTHS = (("step_length_fast", "step_length_slow"),
                ("step_length_left", "step_length_right"))
#: What a fit compares (``target``): the step length asymmetry, or the fast and slow legs'
#: step lengths in metres (the model's through the protocol's leg length), or the energy
#: time course alone (the observations are an energy table, :func:`load_energy`).
TARGETS = ("step_length_asymmetry", "step_lengths", "energy")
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
METHOD = ("Adam (optax.adam) on the mean squared difference between the observed step "
          "length asymmetry and the model's, the average over participants_model simulated "
          "participants with common random numbers (the same keys every evaluation); "
          "forward-mode gradients (jax.jvp); log space for positive parameters; several "
          "starts, the best kept")
#: Cells per parameter of ``method="grid"`` (default: the follow-up work's 20 x 20).
GRID = 20
#: The optimisers (``fit(method=...)``, ``locad fit --method``) and their descriptions.
METHODS = {
    "gradient": METHOD,
    "cmaes": ("CMA-ES (the cmaes package's CMA) in the free space, one run per fit unit and "
              "start, every candidate of a generation simulated in one batch with common "
              "random numbers; the best point seen is kept"),
    "grid": ("every cell of a grid (cells per parameter over the bounds, evenly in log for a "
             "scale spanning decades), each cell's K replicate simulations (common random "
             "numbers) run once for all fit units; the best cell kept, flagged when on the "
             "grid's edge"),
}
INTERVAL = ("95% basic bootstrap over participants of the per-participant fits: participants "
            "resampled with replacement, mean of their fitted values in the free (log) space, "
            "the group fit shifted by the 2.5/97.5 percentiles of that mean about its average")


# --- Observed data ---------------------------------------------------------------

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
                             f"{_plain(df[c].iloc[i])!r} in row {int(df[ROW].iloc[i])}")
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
        who = f"participant {_plain(few.index[0])} has {int(few.iloc[0])}" if len(few) else "no"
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
                             f"{_plain(df[count_column].iloc[i])!r} in row {i + 1}")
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


def _plain(x):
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
        raise ValueError(f"{where}: column 'condition': {_plain(df['condition'].iloc[i])!r} in "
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
            raise ValueError(f"{where}: fast leg {_plain(legs.iloc[i])!r} in row "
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
                             f"{_plain(df[col].iloc[i])!r} in row {int(df[ROW].iloc[i])}")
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
                         f"index), got {_plain(s[i])!r} in row {int(df[ROW].iloc[i])}")
    if not np.isfinite(df["step_length_asymmetry"].to_numpy()).all():
        raise ValueError(f"{where}: column 'step_length_asymmetry' has an infinite value")
    df["stride"] = df["stride"].astype(np.int64)
    key = ["participant", "stride"] + (["condition"] if isinstance(experiment, dict) else [])
    dup = df.duplicated(key)
    if dup.any():
        r = df[dup].iloc[0]
        raise ValueError(f"{where}: columns {', '.join(map(repr, key))}: participant "
                         f"{_plain(r['participant'])} has stride {int(r['stride'])} twice "
                         + (f"in condition {_plain(r['condition'])} " if len(key) > 2 else "")
                         + f"(row {int(r[ROW])})")
    if df.empty:
        raise ValueError(f"{where}: column 'step_length_asymmetry': no valid rows")
    counts = df.groupby("participant").size()
    few = counts[counts < MIN_STRIDES]
    if len(few):
        raise ValueError(f"{where}: column 'step_length_asymmetry': participant "
                         f"{_plain(few.index[0])} has {int(few.iloc[0])} valid strides, needs at "
                         f"least {MIN_STRIDES}")
    return df.sort_values(["participant", "stride"]).reset_index(drop=True)


# --- Free-space transforms -------------------------------------------------------

class Transform(NamedTuple):
    """A fitted parameter's map to and from the optimiser's free space (``condition``:
    the index of the condition it applies to, -1: all; ``label``: that condition's)."""

    name: str
    kind: str          # "log", "logit" or "identity"
    lo: float | None
    hi: float | None
    condition: int = -1
    label: str = ""

    @property
    def key(self) -> str:
        """Its name in the results: ``name``, or ``name@label`` for one condition's."""
        return self.name if self.condition < 0 else f"{self.name}@{self.label}"

    def to_free(self, x):
        x = np.asarray(x, float)
        if self.kind == "log":
            return np.log(x - self.lo)
        if self.kind == "logit":
            u = (x - self.lo) / (self.hi - self.lo)
            return np.log(u) - np.log1p(-u)
        return x

    def from_free(self, z):
        import jax.numpy as jnp

        if self.kind == "log":
            return self.lo + jnp.exp(z)
        if self.kind == "logit":
            return self.lo + (self.hi - self.lo) * (1.0 / (1.0 + jnp.exp(-z)))
        return z


#: :func:`stride_times` of the experiments seen last, by their :meth:`Experiment.to_dict`.
_TIMES: dict = {}


def stride_times(experiment):
    """``(t_start, t_end, phase)`` (s, s, labels) of the experiment's strides, from one
    participant at the experiment's own parameters (seed 0): the stride timing that
    phase- and time-aligned observations are matched to. Simulated once per experiment
    (the observations, the energy table and the energy's onset all read it)."""
    import json

    from . import runner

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
                         + f", got {_plain(r[col])!r} in row {int(r[ROW])}")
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
            raise ValueError(f"{where}: column 'time_s': {_plain(r['time_s'])!r} in row "
                             f"{int(r[ROW])} is not a time within experiment "
                             f"{experiment.name!r} (0 to {t1[-1]:.1f} s)")
        ok = ts.notna().to_numpy()
        stride[ok] = np.searchsorted(t0, ts.to_numpy()[ok], side="right") - 1
    df["stride"] = stride
    return df


def transforms(names, bounds: dict | None = None) -> list:
    """One :class:`Transform` per name, from the parameter tree's ranges, or from
    ``bounds`` ``{name: (lo, hi)}`` (inside the range: a logit on them); ValueError
    names an unknown or non-scalar parameter, or bounds outside its range."""
    known = specs()
    out = []
    if not names:
        raise ValueError("fit: name at least one parameter")
    if len(set(names)) != len(names):
        raise ValueError(f"fit {','.join(names)}: a parameter is named twice")
    for n in names:
        if n not in known:
            raise ValueError(f"fit {n}: unknown parameter (`locad params` lists them)")
        s = known[n].spec
        if s.shape:
            raise ValueError(f"fit {n}: only scalar parameters can be fitted (shape {s.shape})")
        lo = None if s.lo is None else float(s.lo)
        hi = None if s.hi is None else float(s.hi)
        if n in (bounds or {}):
            b_lo, b_hi = (float(x) for x in bounds[n])
            if not (b_lo < b_hi and (lo is None or b_lo >= lo) and (hi is None or b_hi <= hi)):
                raise ValueError(f"fit bounds {n}={b_lo:g}:{b_hi:g}: need LO < HI inside its "
                                 f"range [{lo}, {hi}]")
            lo, hi = b_lo, b_hi
        kind = ("logit" if lo is not None and hi is not None else
                "log" if lo is not None else "identity")
        out.append(Transform(n, kind, lo, hi))
    unknown = set(bounds or {}) - set(names)
    if unknown:
        raise ValueError(f"fit bounds {sorted(unknown)[0]}: not a fitted parameter "
                         f"({', '.join(names)})")
    return out


# --- The model's curve and the loss ----------------------------------------------

def model_sla(records):
    """(K, R) step length asymmetry of the records ``theta_end`` (K, R, 2) and
    ``v_belt`` (K, R, 2): the table's ``step_length_asymmetry``, in JAX (NaN from a
    participant's fall on, as the table)."""
    import jax.numpy as jnp

    sla = step_length_asymmetry(records["theta_end"], records["v_belt"])
    return jnp.where(records["fallen"], jnp.nan, sla)


def model_step_lengths(records, leg_length):
    """(K, R, 2) the fast and the slow leg's step lengths (m) of the records ``theta_end``
    and ``v_belt`` (fast: the step landing on the belt faster at the stride's start, belt 1
    when tied; :data:`SLA_CONVENTION`), NaN from a participant's fall on."""
    import jax.numpy as jnp

    D = step_lengths(records["theta_end"]) * leg_length          # odd (lands on belt 2), even
    v = records["v_belt"]
    belt2_fast = (jnp.abs(v[..., 1]) > jnp.abs(v[..., 0]))[..., None]
    fast_slow = jnp.where(belt2_fast, D, D[..., ::-1])
    return jnp.where(records["fallen"][..., None], jnp.nan, fast_slow)


def model_energy(records, onset: int = -1, tau: float = 1.0):
    """(K, R) the energy rate as calorimetry sees it (the table's
    ``metabolic_rate_calorimetry``: :func:`~locad_jax.workflows.measures.calorimetry` of the
    stride energy rate, lag ``tau`` in time units), or its percent change from stride
    ``onset`` (>= 0), per participant; NaN from a participant's fall on."""
    import jax
    import jax.numpy as jnp

    rate = energy_rate(records["step_energy"], records["step_time"])
    lagged = jax.vmap(lambda r, t: calorimetry(r, t, tau))(rate, records["t_end"])
    if onset >= 0:
        lagged = 100.0 * (lagged / lagged[:, onset:onset + 1] - 1.0)
    return jnp.where(records["fallen"], jnp.nan, lagged)


def model_values(records, target: str = "step_length_asymmetry", leg_length=1.0, energy=()):
    """(K, R, C) what a fit compares (``target``, :data:`TARGETS`): the step length
    asymmetry (:func:`model_sla`, one channel) or the fast and slow step lengths in metres
    (two), then with ``energy = (onset, tau)`` the energy channel (:func:`model_energy`);
    ``target="energy"``: the energy channel alone."""
    import jax.numpy as jnp

    out = []
    if target == "step_lengths":
        out.append(model_step_lengths(records, leg_length))
    elif target != "energy":
        out.append(model_sla(records)[..., None])
    if energy:
        out.append(model_energy(records, *energy)[..., None])
    return jnp.concatenate(out, axis=-1)


def population_curve(records, target: str = "step_length_asymmetry", leg_length=1.0,
                     energy=()):
    """(R, C) mean of :func:`model_values` over participants still walking (NaN where
    none is)."""
    import jax.numpy as jnp

    y = model_values(records, target, leg_length, energy)
    ok = jnp.isfinite(y)
    n = ok.sum(axis=0)
    return jnp.where(n > 0, jnp.where(ok, y, 0.0).sum(axis=0) / jnp.maximum(n, 1), jnp.nan)


class Problem(NamedTuple):
    """Everything a loss evaluation needs besides the free parameters (built by
    :func:`problem`)."""

    keys: object          # (K,) model participants' keys (common random numbers)
    params: object        # Params, every leaf (K,) + its shape
    schedule: object      # BeltSchedule, shared or (K, ...)
    config: object        # resolved Config (records theta_end, v_belt, fallen)
    transforms: tuple     # Transform per fitted name
    scale: tuple          # per name: None, or (K,) per-participant factors (learning-rate spread)
    strides: np.ndarray   # (R,) observed stride indices (sorted, unique)
    observed: np.ndarray  # (P, R, C) observed values (0 where missing)
    weights: np.ndarray   # (U, P, R, C) weight of each observation in each unit's loss
    leg_length: object    # () the protocol's leg length (m)
    channel_weights: object  # (C,) weight of each channel's mean squared difference
    target: str           # what the step-length channels compare (TARGETS)
    conditions: int       # N: conditions (blocks of K / N model participants, channels
                          #   condition-major)
    energy: tuple         # () without an energy channel, else (onset stride or -1,
                          #   calorimetry lag in time units): the last channel's model


def unit_losses(z, prob: Problem):
    """``(losses (U,), curves (U, R, C))`` of each fit unit at free parameters ``z``
    (U, n): for unit u, the weighted mean squared difference between the model
    curve at ``z[u]`` (at the observed strides) and the observed values. The
    model runs U x K participants in one batch."""
    import jax
    import jax.numpy as jnp

    U, K, N = z.shape[0], prob.keys.shape[0], prob.conditions
    tile = lambda a: jnp.reshape(jnp.broadcast_to(a, (U,) + a.shape), (U * a.shape[0],) + a.shape[1:])
    params = jax.tree_util.tree_map(tile, prob.params)
    for i, tr in enumerate(prob.transforms):
        v = jnp.repeat(tr.from_free(z[:, i]), K)
        if prob.scale[i] is not None:
            v = v * jnp.tile(jnp.asarray(prob.scale[i]), U)
        if tr.condition >= 0:   # one condition's rows (conditions are blocks of K / N)
            rows = jnp.tile(jnp.arange(K) // (K // N) == tr.condition, U)
            v = jnp.where(rows, v, flat_params(params)[tr.name])
        params = replace_params(params, **{tr.name: v})
    sched = prob.schedule
    if jnp.ndim(sched.t) == 2:
        sched = jax.tree_util.tree_map(tile, sched)
    res = simulate_population_traced(tile(prob.keys), params, sched, prob.config)
    recs = {k: jnp.reshape(v, (U, N, K // N) + v.shape[1:]) for k, v in res.records.items()}
    curve = jax.vmap(jax.vmap(
        lambda r: population_curve(r, prob.target, prob.leg_length, prob.energy)))(
        recs)[:, :, prob.strides]                                       # (U, N, R, C / N)
    curve = jnp.moveaxis(curve, 1, 2).reshape(U, curve.shape[2], -1)   # (U, R, C)
    return _combine(curve, prob.observed, prob.weights, prob.channel_weights, jnp), curve


def _channel_sums(curve, observed, weights, xp):
    """``(ss, n)`` (U, C): per unit and channel, the weighted sum of squared differences of
    ``curve`` (U, R, C) from ``observed`` (P, R, C) under ``weights`` (U, P, R, C), and the
    weights' sum."""
    curve = xp.where(xp.isfinite(curve), curve, 1.0)                    # all fell: a large miss
    resid = curve[:, None] - observed[None]                             # (U, P, R, C)
    return (weights * resid ** 2).sum(axis=(1, 2)), weights.sum(axis=(1, 2))


def _combine(curve, observed, weights, channel_weights, xp):
    """Per unit: the channels' weighted mean squared differences (:func:`_channel_sums`),
    summed with ``channel_weights`` (C,); a channel a unit does not observe adds 0."""
    num, den = _channel_sums(curve, observed, weights, xp)
    return (channel_weights[None, :] * num / xp.where(den > 0, den, 1.0)).sum(axis=-1)


def loss_and_grad(z, prob: Problem):
    """``(losses (U,), gradients (U, n), curves (U, R))`` at free parameters ``z`` (U, n).

    Forward mode (:func:`locad_jax.population.differentiable.forward_gradients`:
    the units' losses are separate, so one tangent per fitted parameter gives
    every unit's own partial derivative).
    """
    return forward_gradients(lambda zz: unit_losses(zz, prob), z)


_STATIC = ("config", "transforms", "target", "conditions", "energy")


def _split(prob: Problem):
    """``(arrays, static)`` of a problem: its array fields (a dict) and the hashable
    rest, so that one compiled program serves every fit of the same shapes."""
    d = prob._asdict()
    return ({k: v for k, v in d.items() if k not in _STATIC},
            tuple(d[k] for k in _STATIC))


def _loss_and_grad_flat(z, arrays, static):
    return loss_and_grad(z, Problem(**arrays, **dict(zip(_STATIC, static))))


_loss_and_grad_jit = compiler.jit(_loss_and_grad_flat, static_argnames=("static",))


def _losses_flat(z, arrays, static):
    return unit_losses(z, Problem(**arrays, **dict(zip(_STATIC, static))))


_losses_jit = compiler.jit(_losses_flat, static_argnames=("static",))


# --- The fit ---------------------------------------------------------------------

class FitResult(NamedTuple):
    """Result of :func:`fit`.

    Attributes:
      names: fitted parameters.
      values: ``{name: group value}``.
      ci: ``{name: (low, high)}`` 95% interval of the group value (NaN with
        fewer than 2 participants).
      participants: DataFrame, one row per participant: ``participant``, one
        column per fitted parameter, ``loss``, ``converged``.
      loss: the group fit's loss (mean squared difference).
      converged: whether the group fit converged.
      iterations: Adam iterations run.
      curves: DataFrame ``unit`` ("group" or the participant), ``stride``,
        ``model`` (fitted curve), of each unit at the observed strides.
      observed: the observed table used.
      info: method, interval, experiment, strides, seed, K, starts, timing.
    """

    names: tuple
    values: dict
    ci: dict
    participants: object
    loss: float
    converged: bool
    iterations: int
    curves: object
    observed: object
    info: dict


def problem(observed, experiment, names, n_strides: int, seed: int, participants_model: int,
            start_values=None, bounds=None, target: str = "step_length_asymmetry",
            energy=None, energy_onset: int = -1, energy_weight: float = 1.0,
            units: str = "participants", per_condition=()):
    """The :class:`Problem` of fitting ``names`` to ``observed`` (checked; None with
    ``target="energy"``) and the energy table ``energy`` (:func:`load_energy`; its channel
    weighted by ``energy_weight``, a percent change from stride ``energy_onset`` or, -1,
    the rate itself). ``units``: the fit units after the group, each participant
    (``"participants"``) or the group without each participant (``"leave-one-out"``).

    ``experiment``: one experiment, or ``{label: experiment}`` of several conditions
    (``observed``'s ``condition`` column holds the labels; K model participants each, the
    same keys; ``per_condition``: names fitted per condition, the others shared)."""
    import jax
    import jax.numpy as jnp

    if target not in TARGETS:
        raise ValueError(f"fit target={target!r}: must be one of {', '.join(TARGETS)}")
    if target == "energy" and energy is None:
        raise ValueError("fit target='energy': give the energy table (--energy, or the "
                         "observations as one)")
    conds = experiment if isinstance(experiment, dict) else {"": experiment}
    labels, exps = list(conds), list(conds.values())
    N = len(exps)
    if N > 1 and energy is not None:
        raise ValueError("fit: energy with several conditions is not supported yet")
    unknown = sorted(set(per_condition) - set(names))
    if unknown:
        raise ValueError(f"--per-condition {unknown[0]}: not a fitted parameter")
    if per_condition and N < 2:
        raise ValueError("--per-condition: needs several conditions (--condition)")
    if len({tuple(sorted(e.config.items())) for e in exps}) > 1:
        raise ValueError("fit conditions: their experiments must select the same components "
                         f"(configs: {[e.config for e in exps]})")
    columns = ([] if target == "energy" else ["step_length_asymmetry"]
               if target == "step_length_asymmetry" else list(STEP_LENGTHS[0]))
    missing = [c for c in columns if c not in observed.columns]
    if missing:
        raise ValueError(f"fit target={target!r}: the observations have no column "
                         f"{missing[0]!r} (give per-leg step lengths in metres)")

    trs = []
    for tr in transforms(names, bounds):
        trs += ([tr._replace(condition=c, label=str(labels[c])) for c in range(N)]
                if tr.name in per_condition else [tr])
    keys = participant_keys(seed, participants_model)
    parts_p, parts_s, scale_c = [], [], []
    for e in exps:
        params, schedule = e.population(keys, **(start_values or {}))
        validate_params(params, participants_model)
        flat = flat_params(params)
        sc = []
        for tr in trs:
            if tr.name in e.varied:
                raise ValueError(f"fit {tr.name}: experiment {e.name!r} draws it per "
                                 "participant (varied); it cannot be fitted")
            v = np.asarray(flat[tr.name], float)
            if v.ndim and e.learning_rate_spread and tr.name == "learning_rate":
                sc.append(v / float(e.params(**(start_values or {})).learning_rate))
            else:
                sc.append(None if N == 1 else np.ones(participants_model))
        parts_p.append(broadcast(params, participants_model))
        parts_s.append(schedule)
        scale_c.append(sc)
    if N == 1:
        params, schedule, scale = parts_p[0], parts_s[0], scale_c[0]
    else:   # conditions as blocks of K rows: batched parameters and padded schedules
        params = jax.tree_util.tree_map(lambda *a: np.concatenate([np.asarray(x) for x in a]),
                                        *parts_p)
        n_knots = max(int(np.shape(s.t)[-1]) for s in parts_s)
        rows = [_batched(s, n_knots, participants_model) for s in parts_s]
        schedule = sch_mod.BeltSchedule(t=np.concatenate([r.t for r in rows]),
                                        v=np.concatenate([r.v for r in rows]))
        scale = [np.concatenate([sc[i] for sc in scale_c]) for i in range(len(trs))]
        keys = jnp.concatenate([keys] * N)
    record = ("theta_end", "v_belt", "fallen") + (
        ("step_energy", "step_time", "t_end") if energy is not None else ())
    params, schedule, config, _ = check_run(
        params, schedule, Config(n_strides=n_strides, record=record, **exps[0].config),
        N * participants_model)
    tables = ([(observed[observed["stride"] < n_strides], columns)] if columns else []) + (
        [(energy[energy["stride"] < n_strides], ["energy"])] if energy is not None else [])
    parts = list(dict.fromkeys(p for t, _ in tables for p in t["participant"]))
    strides = np.unique(np.concatenate([t["stride"].to_numpy() for t, _ in tables]))
    P, R = len(parts), len(strides)
    C = N * sum(len(c) for _, c in tables)
    Y = np.zeros((P, R, C))
    M = np.zeros((P, R, C))
    pi = {p: j for j, p in enumerate(parts)}
    at = 0
    for t, cols in tables:
        ri = np.searchsorted(strides, t["stride"].to_numpy())
        pj = np.array([pi[p] for p in t["participant"]])
        cj = at + (t[CONDITION_INDEX].to_numpy() * len(cols) if N > 1 else 0)
        vals = t[cols].to_numpy(float)
        for k in range(len(cols)):
            Y[pj, ri, cj + k] = np.nan_to_num(vals[:, k])
            M[pj, ri, cj + k] = np.isfinite(vals[:, k])
        at += N * len(cols)
    if units == "leave-one-out":
        W = np.concatenate([M[None], M[None] * (1.0 - np.eye(P))[:, :, None, None]])
    else:
        W = np.concatenate([M[None], M[:, None] * np.eye(P)[:, :, None, None]])   # group, each
    cw = np.ones(C)
    if energy is not None:
        cw[-1] = energy_weight
    tau = CALORIMETRY_TAU_S / C_.time_unit(exps[0].protocol.leg_length)
    return Problem(keys, params, schedule, config, tuple(trs),
                   tuple(None if x is None else jnp.asarray(x) for x in scale),
                   jnp.asarray(strides), jnp.asarray(Y), jnp.asarray(W),
                   jnp.asarray(float(exps[0].protocol.leg_length)), jnp.asarray(cw), target, N,
                   (int(energy_onset), float(tau)) if energy is not None else ()), parts


def _batched(schedule, n_knots: int, K: int):
    """A shared or (K, ...) batched belt schedule as K rows of ``n_knots`` knots (flat
    knots appended far in the future, :func:`locad_jax.model.schedule.pad_schedule`)."""
    t, v = np.asarray(schedule.t), np.asarray(schedule.v)
    if t.ndim == 1:
        s = sch_mod.pad_schedule(schedule, n_knots)
        t, v = np.asarray(s.t), np.asarray(s.v)
        return sch_mod.BeltSchedule(t=np.broadcast_to(t, (K,) + t.shape),
                                    v=np.broadcast_to(v, (K,) + v.shape))
    extra = n_knots - t.shape[1]
    t_pad = max(sch_mod.PAD_TIME, float(t[:, -1].max()) + 1.0) + np.arange(extra, dtype=float)
    return sch_mod.BeltSchedule(
        t=np.concatenate([t, np.broadcast_to(t_pad, (K, extra))], axis=1),
        v=np.concatenate([v, np.repeat(v[:, -1:], extra, axis=1)], axis=1))


#: Without bounds, the starts of a parameter bounded below span this factor either side
#: of its starting value (log space); a parameter bounded on both sides, its whole range.
START_SPAN = 10.0


def start_points(z0, starts: int, trs=None) -> np.ndarray:
    """(starts, n) starting points in the free space: the first ``z0`` (n,), the others
    spanning each parameter's range (``trs``' transforms: evenly inside a bounded
    range; a factor :data:`START_SPAN` either side of ``z0`` in log space; +-max(|z0|,
    1) otherwise), each parameter's in a different order."""
    z0 = np.asarray(z0, float)
    if starts == 1:
        return z0[None]
    out = np.empty((starts, len(z0)))
    out[0] = z0
    k = starts - 1
    offsets = np.linspace(-1, 1, k) if k > 1 else np.array([-1.0])   # of the span, in turn
    for i in range(len(z0)):
        kind = "log" if trs is None else trs[i].kind
        if kind == "logit":
            u = (np.arange(k) + 0.5) / k
            pts = np.log(u) - np.log1p(-u)
        elif kind == "log":
            pts = z0[i] + math.log(START_SPAN) * offsets
        else:
            pts = z0[i] + max(abs(z0[i]), 1.0) * offsets
        out[1:, i] = pts if i % 2 == 0 else pts[::-1]
    return out


def fit(observed, experiment, names=("learning_rate",), n_strides: int | None = None,
        seed: int = 0, participants_model: int = 8, starts: int = 3,
        participant_starts: int = 1, iterations: int = 40,
        step: float = 0.1, tol: float = 0.03, bootstrap: int = 2000,
        start_values: dict | None = None, bounds: dict | None = None,
        progress: bool = False, target: str = "step_length_asymmetry",
        method: str = "gradient", grid: int = GRID, energy=None,
        energy_onset: str | None = None, energy_weight: float = 1.0,
        units: str = "participants", per_condition=()) -> FitResult:
    """Fit parameters to observed step length asymmetry (or step lengths), per participant
    and for the group.

    Args:
      observed: a DataFrame (checked as :func:`load_observed`) or a file path.
      experiment: an :class:`~locad_jax.workflows.experiments.Experiment` or its name; or
        ``{label: experiment}`` of several conditions fitted jointly (``observed``'s
        ``condition`` column holds the labels; each condition's model curve from its own
        experiment, the same K keys).
      names: scalar parameters to fit (dotted names of ``locad params``).
      n_strides: strides simulated (default: up to the last observed stride);
        observed strides at or beyond it are ignored.
      seed: seed of the K model participants' keys (common random numbers).
      participants_model: K, simulated participants averaged into the model curve.
      starts: starting points of the group fit (the experiment's values, or
        ``start_values``, then points spanning each parameter's range:
        :func:`start_points`); the lowest loss reached is kept.
      participant_starts: starting points of each participant's fit (the
        first of the group's; gradient method).
      iterations: Adam iterations (gradient) or generations (cmaes).
      step: Adam's step size in the free space (cosine-decayed to 10%).
      tol: converged when the last 5 iterates of the kept run lie within
        ``tol`` of the kept point in the free space (3% in log space); never
        with fewer than 5 iterations.
      bootstrap: bootstrap resamples of participants for the group's interval.
      start_values: parameter values to start from instead of the experiment's.
      bounds: ``{name: (lo, hi)}``: fit inside these bounds (and span them with
        the starts).
      progress: print one line per 10 iterations.
      target: what is compared (:data:`TARGETS`): the step length asymmetry, or the fast
        and slow legs' step lengths in metres (observations with per-leg lengths).
      method: the optimiser (:data:`METHODS`): ``"gradient"`` (Adam), ``"cmaes"`` (CMA-ES
        from ``starts`` points for the group, one for each participant) or ``"grid"``
        (``grid`` cells per parameter; ``starts`` and ``iterations`` unused).
      grid: cells per parameter of the grid method.
      energy: an energy time course (:func:`load_energy`: a DataFrame or a file) fitted
        jointly (``target="energy"``: ``observed`` is the energy table, fitted alone),
        against the model's energy rate through its calorimetry lag at the observed
        strides.
      energy_onset: the phase whose first stride an ``energy_percent_change`` is relative
        to (model and data alike).
      energy_weight: the energy channel's weight: the loss is the step-length channels'
        mean squared difference plus ``energy_weight`` times the energy's.
      units: ``"participants"``: after the group, each participant fitted alone;
        ``"leave-one-out"``: the group without each participant (the ``participants``
        table then holds those fits, ``info["held_out"]`` each participant's loss at the
        fit without them; no bootstrap interval).
      per_condition: names (of ``names``) fitted separately per condition, reported as
        ``name@label``; the others are shared across a participant's conditions.

    Returns:
      :class:`FitResult`.
    """
    import pandas as pd

    t0 = time.perf_counter()
    conds = None
    if isinstance(experiment, dict):
        if not experiment:
            raise ValueError("fit: no conditions given")
        conds = {str(k): e if isinstance(e, Experiment) else find(e)
                 for k, e in experiment.items()}
        exp = next(iter(conds.values()))
    else:
        exp = experiment if isinstance(experiment, Experiment) else find(experiment)
    if target == "energy":
        observed, energy = None, observed
    elif not isinstance(observed, pd.DataFrame):
        observed = load_observed(observed, conds or exp)
    elif ROW not in observed.columns:   # not checked yet (load_observed adds ROW)
        observed = check_observed(observed, experiment=conds or exp)
    if conds is not None:
        observed = with_conditions(observed, conds)
    onset = -1
    if energy is not None:
        if not (isinstance(energy, pd.DataFrame) and "energy" in energy.columns):
            energy = load_energy(energy, exp)
        onset = _energy_onset(energy, exp, energy_onset)
        if not (isinstance(energy_weight, (int, float)) and energy_weight > 0):
            raise ValueError(f"fit energy_weight={energy_weight!r}: must be a number > 0")
    tables = [t for t in (observed, energy) if t is not None]
    names = tuple(names)
    if method not in METHODS:
        raise ValueError(f"fit method={method!r}: must be one of {', '.join(METHODS)}")
    if units not in ("participants", "leave-one-out"):
        raise ValueError(f"fit units={units!r}: must be participants or leave-one-out")
    for flag, v, lo in (("participants_model", participants_model, 1), ("starts", starts, 1),
                        ("grid", grid, 2),
                        ("participant_starts", participant_starts, 1),
                        ("iterations", iterations, 1), ("bootstrap", bootstrap, 0)):
        if not isinstance(v, (int, np.integer)) or v < lo:
            raise ValueError(f"fit {flag}={v!r}: must be an integer >= {lo}")
    exps = list(conds.values()) if conds else [exp]
    for t in tables:
        limit = (np.array([e.n_strides for e in exps])[t[CONDITION_INDEX].to_numpy()]
                 if conds else exp.n_strides)
        beyond = t[t["stride"].to_numpy() >= limit]
        if len(beyond):
            r = beyond.iloc[0]
            e = exps[int(r[CONDITION_INDEX])] if conds else exp
            raise ValueError(f"observed row {int(r[ROW])}: stride {int(r['stride'])} is beyond "
                             f"experiment {e.name!r}, which has {e.n_strides} strides "
                             f"(0 to {e.n_strides - 1})")
    last = max(int(t["stride"].max()) for t in tables)
    n_strides = last + 1 if n_strides is None else int(n_strides)
    if n_strides < 1:
        raise ValueError(f"fit n_strides={n_strides}: must be >= 1")
    if onset >= n_strides:
        raise ValueError(f"fit n_strides={n_strides}: the energy's onset (stride {onset}) is "
                         "beyond it")
    kept_tables = [t[t["stride"] < n_strides] for t in tables]
    for t, k in zip(tables, kept_tables):
        few = k.groupby("participant").size().reindex(t["participant"].unique(), fill_value=0)
        if (few < MIN_STRIDES).any():
            raise ValueError(f"fit n_strides={n_strides}: participant "
                             f"{_plain(few.index[few < MIN_STRIDES][0])} keeps {int(few.min())} "
                             f"observed strides below it, needs {MIN_STRIDES}")
    kept = kept_tables[0]
    prob, parts = problem(None if observed is None else kept, conds or exp, names, n_strides,
                          seed, participants_model, start_values, bounds, target,
                          None if energy is None else kept_tables[-1], onset, energy_weight,
                          units, tuple(per_condition))
    if units == "leave-one-out" and len(parts) < 2:
        raise ValueError("fit units='leave-one-out': needs at least 2 participants")
    trs = prob.transforms
    base = [flat_params(e.params(**(start_values or {}))) for e in exps]
    z0 = np.array([tr.to_free(float(base[max(tr.condition, 0)][tr.name])) for tr in trs])
    if not np.all(np.isfinite(z0)):
        bad = trs[int(np.flatnonzero(~np.isfinite(z0))[0])]
        raise ValueError(f"fit {bad.name}: its starting value is on or outside its range's "
                         "edge (or its bounds); give a start inside them")
    U = 1 + len(parts)
    pts = start_points(z0, max(starts, participant_starts), trs)
    if method == "gradient":
        found = _gradient(prob, pts, U, starts, participant_starts, iterations, step, tol,
                          progress)
    elif method == "cmaes":
        found = _cmaes(prob, pts, U, starts, iterations, tol, seed, progress)
    else:
        found = _grid(prob, trs, z0, grid, progress)
    zb, loss_u, converged = found.z, found.loss, found.converged
    values = np.stack([np.asarray(tr.from_free(zb[:, i])) for i, tr in enumerate(trs)], axis=1)
    rng = np.random.default_rng(seed)
    ci = {}
    for i, tr in enumerate(trs):
        zi = zb[1:, i]
        if len(parts) >= 2 and bootstrap > 0 and units == "participants":
            means = zi[rng.integers(0, len(zi), (bootstrap, len(zi)))].mean(axis=1)
            q = np.percentile(means, [2.5, 97.5]) - means.mean()
            lo_hi = [float(tr.from_free(zb[0, i] + d)) for d in q]
        else:
            lo_hi = [math.nan, math.nan]
        ci[tr.key] = tuple(lo_hi)
    table = pd.DataFrame({"participant": parts,
                          **{tr.key: values[1:, i] for i, tr in enumerate(trs)},
                          "loss": loss_u[1:], "converged": converged[1:]})
    labels = ["group"] + list(parts)
    R = len(prob.strides)
    fitted = found.curve                                                        # (U, R, C)
    columns = {"model": fitted[..., 0].reshape(-1)}
    if target == "step_lengths":
        f, sl = fitted[..., 0], fitted[..., 1]
        columns = {"model": ((f - sl) / (f + sl)).reshape(-1),
                   "model_step_length_fast": f.reshape(-1),
                   "model_step_length_slow": sl.reshape(-1)}
    if energy is not None:
        columns["model_energy"] = fitted[..., -1].reshape(-1)
        if target == "energy":
            columns["model"] = columns["model_energy"]
    curves = pd.DataFrame({"unit": np.repeat(np.array(labels, dtype=object), R),
                           "stride": np.tile(np.asarray(prob.strides), U), **columns})
    w, obs_a, cw = (np.asarray(a) for a in (prob.weights, prob.observed, prob.channel_weights))
    extra = {}
    if units == "leave-one-out":   # each participant's loss at the fit without them
        extra["held_out"] = {
            str(_plain(p)): float(_combine(found.curve[j + 1][None], obs_a,
                                           (w[0] - w[j + 1])[None], cw, np)[0])
            for j, p in enumerate(parts)}
    ss, _ = _channel_sums(found.curve[:1], obs_a, w[:1], np)
    info = {"method": METHODS[method], "optimiser": method, "interval": INTERVAL,
            "units": units, "observations": int(w[0].sum()),
            "residual_ss": float((cw * ss[0]).sum()), **extra,
            "experiment": exp.name if conds is None else
            ", ".join(f"{k}={e.name}" for k, e in conds.items()), "target": target,
            "conditions": None if conds is None else {k: e.name for k, e in conds.items()},
            "per_condition": list(per_condition),
            "energy": None if energy is None else {
                "column": "energy_percent_change" if onset >= 0 else "energy_rate",
                "onset_phase": energy_onset, "onset_stride": onset, "weight": energy_weight,
                "model": "the stride energy rate through the calorimetry lag "
                         f"({CALORIMETRY_TAU_S:g} s), at the observed strides",
                "rows": int(len(kept_tables[-1]))},
            "step_length_asymmetry": SLA_CONVENTION,
            "leg_length_m": float(exp.protocol.leg_length),
            "experiment_spec": exp.to_dict() if conds is None else
            {k: e.to_dict() for k, e in conds.items()},
            "strides": n_strides, "seed": seed, "participants_model": participants_model,
            "starts": starts, "iterations": iterations, "step": step, "tol": tol,
            "bootstrap": bootstrap, "observed_participants": len(parts),
            "observed_rows": int(len(kept)),
            "transforms": {tr.key: tr.kind for tr in trs},
            "start_values": {tr.key: float(tr.from_free(z0[i])) for i, tr in enumerate(trs)},
            "group_start_points": {tr.key: [float(tr.from_free(v)) for v in pts[:starts, i]]
                                   for i, tr in enumerate(trs)},
            "participant_starts": participant_starts, **found.info,
            "bounds": {tr.key: [tr.lo, tr.hi] for tr in trs},
            "warnings": fit_warnings(bool(converged[0]), converged[1:], parts, method),
            "wall_s": time.perf_counter() - t0}
    return FitResult(tuple(tr.key for tr in trs),
                     {tr.key: float(values[0, i]) for i, tr in enumerate(trs)}, ci,
                     table, float(loss_u[0]), bool(converged[0]), found.iterations, curves,
                     kept, info)


def _energy_onset(energy, exp, phase):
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


class Found(NamedTuple):
    """What an optimiser found, per fit unit (the group, then each participant)."""

    z: np.ndarray          # (U, n) best point in the free space
    loss: np.ndarray       # (U,) its loss
    curve: np.ndarray      # (U, R, C) its model curve at the observed strides
    converged: np.ndarray  # (U,) bool
    iterations: int        # iterations (gradient), generations (cmaes) or 1 (grid)
    info: dict             # method-specific settings and figures for fit.json


def _gradient(prob, pts, U, starts, participant_starts, iterations, step, tol, progress):
    """Adam from ``starts`` points for the group, ``participant_starts`` for each
    participant, all as rows of one batch (Adam is elementwise: independent runs)."""
    import jax.numpy as jnp
    import optax

    unit = np.array([0] * starts + [u for u in range(1, U) for _ in range(participant_starts)])
    which = np.array(list(range(starts)) + list(range(participant_starts)) * (U - 1))
    z = jnp.asarray(pts[which])
    prob_b = prob._replace(weights=jnp.asarray(np.asarray(prob.weights)[unit]))
    opt = optax.adam(optax.cosine_decay_schedule(step, iterations, alpha=0.1))
    state = opt.init(z)
    rows = len(unit)
    best_loss = np.full(rows, np.inf)
    best_z = np.asarray(z).copy()
    best_curve = np.full((rows,) + tuple(prob.observed.shape[1:]), np.nan)
    path = []
    t_fit = time.perf_counter()
    for it in range(iterations):
        zc = np.asarray(z)
        val, g, curve = _loss_and_grad_jit(z, *_split(prob_b))
        upd, state = opt.update(g, state, z)
        z = optax.apply_updates(z, upd)
        val = np.asarray(val)
        path.append(zc)
        better = np.isfinite(val) & (val < best_loss)
        best_loss[better], best_z[better] = val[better], zc[better]
        best_curve[better] = np.asarray(curve)[better]
        if it == 0:
            t_first = time.perf_counter() - t_fit
            initial = val[:starts].tolist()
        if progress and (it % 10 == 0 or it == iterations - 1):
            print(f"  iteration {it + 1}/{iterations}: group loss {val[:starts].min():.4g} "
                  f"({time.perf_counter() - t_fit:.0f} s)", flush=True)
    path = np.stack(path)                                                       # (T, rows, n)
    pick = np.array([np.flatnonzero(unit == u)[np.argmin(best_loss[unit == u])] for u in range(U)])
    zb = best_z[pick]
    moved = np.abs(path[-5:, pick] - zb[None]).max(axis=(0, 2))
    converged = (moved < tol) & np.isfinite(best_loss[pick]) & (iterations >= 5)
    return Found(zb, best_loss[pick], best_curve[pick], converged, iterations,
                 {"group_initial_losses": initial,
                  "group_start_losses": best_loss[:starts].tolist(),
                  "first_iteration_s": t_first})


def _curves(prob, z, chunk: int = 64):
    """(M, R, C) model curves at free points ``z`` (M, n), ``chunk`` points per batch."""
    import jax.numpy as jnp

    out = []
    for lo in range(0, len(z), chunk):
        zz = np.asarray(z[lo:lo + chunk])
        pad = chunk - len(zz) if len(z) > chunk else 0    # one compiled shape for every chunk
        zz = np.concatenate([zz, np.repeat(zz[-1:], pad, axis=0)]) if pad else zz
        w = jnp.broadcast_to(prob.weights[:1], (len(zz),) + prob.weights.shape[1:])
        _, curve = _losses_jit(jnp.asarray(zz), *_split(prob._replace(weights=w)))
        out.append(np.asarray(curve)[:len(zz) - pad])
    return np.concatenate(out)


def _unit_losses_np(prob, curves):
    """(M, U) loss of every unit at each of M curves (M, R, C) (as :func:`unit_losses`)."""
    obs, w, cw = (np.asarray(a) for a in (prob.observed, prob.weights, prob.channel_weights))
    return np.stack([_combine(np.broadcast_to(c, (len(w),) + c.shape), obs, w, cw, np)
                     for c in curves])


def _cmaes(prob, pts, U, starts, generations, tol, seed, progress):
    """CMA-ES (``cmaes.CMA``) per unit and start, every candidate of every unit and start
    of a generation simulated as one batch (common random numbers); the best point seen
    is kept."""
    from cmaes import CMA

    n = pts.shape[1]
    sigma = max(0.25 * float(np.ptp(pts, axis=0).mean()), 1.0)   # free-space units
    runs = [(u, k) for u in range(U) for k in range(starts if u == 0 else 1)]
    opts = [CMA(mean=pts[k].copy(), sigma=float(sigma), seed=seed + 1000 * u + k,
                population_size=max(4 + int(3 * math.log(n)), 6)) for u, k in runs]
    lam = opts[0].population_size
    best = {u: (np.inf, pts[0].copy(), None) for u in range(U)}
    hist = []
    t_fit = time.perf_counter()
    for gen in range(generations):
        cand = np.array([[o.ask() for _ in range(lam)] for o in opts])          # (S, lam, n)
        curves = _curves(prob, cand.reshape(-1, n), chunk=len(runs) * lam)
        losses = _unit_losses_np(prob, curves).reshape(len(runs), lam, U)
        curves = curves.reshape(len(runs), lam, *curves.shape[1:])
        for j, ((u, _), o) in enumerate(zip(runs, opts)):
            f = np.where(np.isfinite(losses[j, :, u]), losses[j, :, u], np.inf)
            o.tell([(cand[j, i], float(min(f[i], 1e300))) for i in range(lam)])
            i = int(np.argmin(f))
            if f[i] < best[u][0]:
                best[u] = (f[i], cand[j, i].copy(), curves[j, i])
        hist.append(np.array([best[u][1] for u in range(U)]))
        if progress and (gen % 10 == 0 or gen == generations - 1):
            print(f"  generation {gen + 1}/{generations}: group loss {best[0][0]:.4g} "
                  f"({time.perf_counter() - t_fit:.0f} s)", flush=True)
    hist = np.stack(hist)                                                       # (T, U, n)
    zb = hist[-1]
    moved = np.abs(hist[-5:] - zb[None]).max(axis=(0, 2))
    loss = np.array([best[u][0] for u in range(U)])
    converged = (moved < tol) & np.isfinite(loss) & (generations >= 5)
    curve = np.stack([best[u][2] for u in range(U)])
    return Found(zb, loss, curve, converged, generations,
                 {"population_size": lam, "sigma0": float(sigma),
                  "evaluations_per_generation": len(runs) * lam})


def grid_axes(trs, z0, cells: int) -> list:
    """Per parameter, the grid's ``cells`` cell centres in the free space: over bounds
    ``[lo, hi]`` evenly in log when ``lo > 0`` and ``hi / lo >= 10`` (a scale spanning
    decades, as a learning rate), else evenly; without an upper bound a factor
    :data:`START_SPAN` either side of the start (log), unbounded +-max(|z0|, 1)."""
    u = (np.arange(cells) + 0.5) / cells
    axes = []
    for i, tr in enumerate(trs):
        if tr.kind == "logit":
            if tr.lo > 0 and tr.hi / tr.lo >= 10:
                values = tr.lo * (tr.hi / tr.lo) ** u
            else:
                values = tr.lo + (tr.hi - tr.lo) * u
            axes.append(tr.to_free(values))
        elif tr.kind == "log":
            axes.append(z0[i] + math.log(START_SPAN) * (2 * u - 1))
        else:
            axes.append(z0[i] + max(abs(z0[i]), 1.0) * (2 * u - 1))
    return axes


def _grid(prob, trs, z0, cells: int, progress):
    """Every unit's loss at every cell of a grid (:func:`grid_axes`), each cell simulated
    once for all units; the best cell kept (not converged where on the grid's edge)."""
    axes = grid_axes(trs, z0, cells)
    z = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(trs))
    t_fit = time.perf_counter()
    curves = _curves(prob, z)
    losses = _unit_losses_np(prob, curves)                                      # (M, U)
    losses = np.where(np.isfinite(losses), losses, np.inf)
    pick = np.argmin(losses, axis=0)
    idx = np.stack(np.unravel_index(pick, (cells,) * len(trs)), axis=1)        # (U, n)
    interior = np.all((idx > 0) & (idx < cells - 1), axis=1)
    if progress:
        print(f"  grid: {len(z)} cells in {time.perf_counter() - t_fit:.0f} s", flush=True)
    return Found(z[pick], losses[pick, np.arange(len(pick))], curves[pick],
                 interior & np.isfinite(losses[pick, np.arange(len(pick))]), 1,
                 {"grid_cells": cells, "grid_points": int(len(z)),
                  "grid_axes": {tr.key: [float(tr.from_free(v)) for v in axes[i]]
                                for i, tr in enumerate(trs)}})


def fit_warnings(converged: bool, participants_converged, parts, method: str = "gradient") -> list:
    """What a reader of a fit must know: a group fit that did not converge (its
    interval is then unreliable; for a grid: its best cell on the grid's edge),
    participants whose fits did not."""
    out = []
    if not converged and method == "grid":
        out.append("the group's best cell is on the grid's edge: the optimum may lie outside "
                   "it; widen --bounds NAME=LO:HI")
    elif not converged:
        out.append("the group fit did not converge: its value and its 95% interval are "
                   "unreliable; give more --iterations, more --starts, --start NAME=VALUE "
                   "nearer the optimum, or --bounds NAME=LO:HI")
    bad = [p for p, c in zip(parts, participants_converged) if not c]
    if bad:
        out.append(f"{len(bad)} of {len(parts)} participants' fits did not converge "
                   f"({', '.join(str(_plain(p)) for p in bad[:5])}"
                   + (", ..." if len(bad) > 5 else "") + ")")
    return out


# --- Output files ----------------------------------------------------------------

def record(res: FitResult) -> dict:
    """The content of ``fit.json``: per fitted parameter the group ``value``, its
    ``ci_low`` / ``ci_high`` and the ``participants``' values; the method, the
    interval's method, the experiment, strides, seed, loss, iterations, versions."""
    import optax

    parts = res.participants
    return {
        "parameters": {n: {"value": res.values[n], "ci_low": res.ci[n][0], "ci_high": res.ci[n][1],
                           "participants": {str(p): float(v) for p, v in
                                            zip(parts["participant"], parts[n])}}
                       for n in res.names},
        "method": res.info["method"], "interval": res.info["interval"],
        "experiment": res.info["experiment"], "experiment_spec": res.info["experiment_spec"],
        "strides": res.info["strides"],
        "seed": res.info["seed"], "participants_model": res.info["participants_model"],
        "loss": res.loss, "target": res.info["target"], "energy": res.info["energy"],
        "loss_unit": {"step_length_asymmetry": "mean squared difference of step length asymmetry",
                      "step_lengths": "mean squared difference of the fast and slow step "
                                      "lengths (m^2)",
                      "energy": "mean squared difference of the energy"}[res.info["target"]]
        + (" plus energy_weight x the energy's" if res.info["energy"] and
           res.info["target"] != "energy" else ""),
        "converged": res.converged, "iterations": res.iterations,
        "ci_reliable": res.converged and len(parts) >= 2,
        "warnings": res.info["warnings"],
        "participant_loss": {str(p): float(v) for p, v in zip(parts["participant"], parts["loss"])},
        "participant_converged": {str(p): bool(v) for p, v in
                                  zip(parts["participant"], parts["converged"])},
        "settings": {k: v for k, v in res.info.items()
                     if k not in ("method", "interval", "experiment", "experiment_spec",
                                  "strides", "seed", "warnings", "target", "energy",
                                  "participants_model", "wall_s")},
        "wall_s": res.info["wall_s"], "version": __version__,
        "versions": {**summary.versions(), "optax": optax.__version__},
    }


def figure(res: FitResult):
    """Fitted against observed curves: one small panel per participant (its
    observations and its fitted curve) and a group panel (every observation, the
    per-stride mean, the group fit)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    parts = list(res.participants["participant"])
    n = len(parts) + 1
    cols = min(n, 4)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, 2.0 * rows), squeeze=False,
                             sharex=True, sharey=True)
    obs, cur = res.observed, res.curves
    lengths = res.info.get("target") == "step_lengths"
    energy = res.info.get("target") == "energy"
    series = ([("step_length_fast", "model_step_length_fast", "fast"),
               ("step_length_slow", "model_step_length_slow", "slow")] if lengths
              else [("energy", "model_energy", None)] if energy
              else [("step_length_asymmetry", "model", None)])
    label = ", ".join(f"{k}={v:.3g}" for k, v in res.values.items())
    ax = axes[0, 0]
    g = cur[cur.unit == "group"]
    for k, (o_col, m_col, leg) in enumerate(series):
        ax.plot(obs.stride, obs[o_col], ".", ms=1.5, color="0.6")
        mean = obs.groupby("stride")[o_col].mean()
        ax.plot(mean.index, mean.values, color="k", lw=0.8,
                label="observed mean" if k == 0 else None)
        ax.plot(g.stride, g[m_col], color=f"C{3 + k}", lw=1.2,
                label="fit" + (f" ({leg})" if leg else ""))
    ax.set_title(f"group: {label}", fontsize=7)
    ax.legend(fontsize=6, frameon=False)
    for j, p in enumerate(parts, start=1):
        ax = axes[j // cols, j % cols]
        o = obs[obs.participant == p]
        c = cur[cur.unit.astype(str) == str(p)]
        for k, (o_col, m_col, _) in enumerate(series):
            ax.plot(o.stride, o[o_col], ".", ms=1.5, color="0.5")
            ax.plot(c.stride, c[m_col], color=f"C{k}", lw=1.0)
        r = res.participants.iloc[j - 1]
        ax.set_title(f"{p}: " + ", ".join(f"{k}={r[k]:.3g}" for k in res.names), fontsize=7)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("stride", fontsize=7)
    for ax in axes[:, 0]:
        ax.set_ylabel("step length (m)" if lengths else
                      res.info["energy"]["column"].replace("_", " ") if energy else
                      "step length asymmetry", fontsize=7)
    for ax in axes.flat:
        ax.tick_params(labelsize=6)
    fig.suptitle(f"locad fit {res.info['experiment']}: {', '.join(res.names)} "
                 f"(K={res.info['participants_model']} model participants)", fontsize=8)
    fig.tight_layout()
    return fig


def write(res: FitResult, out: str, extra: dict | None = None) -> list:
    """Write ``fit.json``, ``fits.csv`` and ``fit.png`` into ``out`` atomically;
    returns their paths."""
    import matplotlib.pyplot as plt

    paths = [os.path.join(out, f) for f in ("fit.json", "fits.csv", "fit.png")]
    writing.write_json({**(extra or {}), **record(res)}, paths[0])
    writing.write_csv(res.participants, paths[1])
    fig = figure(res)
    try:
        writing.save_figure(fig, paths[2])
    finally:
        plt.close(fig)
    return paths
