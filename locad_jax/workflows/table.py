"""Per-stride tables of a population run (one row per participant and stride).

The columns (:func:`columns`: unit and meaning of each) are the table's own
(participant, stride, time, phase), the measures derived from the records
(:func:`locad_jax.workflows.measures.per_stride`) and the columns the stride
and the components declare with their records
(:class:`~locad_jax.model.component.Record`), so a component's record
becomes a column with no change here. They are written into each Parquet
file's schema metadata (:func:`column_metadata`) and into
``docs/COLUMNS.md`` (:func:`columns_markdown`).
"""

import functools

import numpy as np

from ..model import constants as C
from ..model import records as rec_mod
from ..numerics import compiler
from .blocks import block_index
from .protocols import Protocol, phase_codes

#: Records a table needs.
TABLE_RECORDS = ("t_start", "t_end", "v_belt", "J", "f_energy", "theta_end", "stance_time",
                 "step_energy", "step_time", "p_good", "fallen")

_NONDIM_POWER = "non-dim (M g^1.5 L^0.5)"
_STRIDE0 = ("; NaN at stride 0, whose first stance began before the simulation (its start "
            "time is unknown)")

#: The table's own leading columns.
LEADING = {
    "point": ("-", "sweeps only: index of the grid point (its parameter values are columns "
                   "named after the parameters)"),
    "participant": ("-", "participant index j (0-based); its numbers depend only on the seed "
                         "and j"),
    "stride": ("-", "stride index (0-based); a stride runs from one mid-stance on belt 1 to "
                    "the next (an odd step ending on belt 2, then an even step ending on belt 1)"),
    "time_s": ("s", "time at the stride's start (mid-stance)"),
}

#: Measures derived from the records (:func:`locad_jax.workflows.measures.per_stride`).
MEASURES = {
    "step_length_odd": ("leg lengths", "step length of the odd step (ends on belt 2), "
                                       "2 |sin theta_end|"),
    "step_length_even": ("leg lengths", "step length of the even step (ends on belt 1)"),
    "step_length_asymmetry": ("non-dim", "eq. 9, (D_fast - D_slow)/(D_fast + D_slow), relative "
                                         "to the belt faster at the stride's start (belt 1 when "
                                         "tied)"),
    "step_length_asymmetry_belt1fast": ("non-dim", "the release's (D_even - D_odd)/(D_even + "
                                                   "D_odd), eq. 9 when belt 1 is fast"),
    "step_time_asymmetry": ("non-dim", "eq. 9, (T_fast - T_slow)/(T_fast + T_slow) with stance "
                                       "times" + _STRIDE0),
    "step_time_asymmetry_release": ("non-dim", "the release's sign, -step_time_asymmetry"
                                    + _STRIDE0),
    "stride_frequency_hz": ("Hz", "1/(stance time on belt 1 + stance time on belt 2)" + _STRIDE0),
    "stride_period": ("s", "duration of the stride's two steps, mid-stance to mid-stance "
                           "(defined from stride 0, unlike stride_frequency_hz)"),
    "energy_rate": (_NONDIM_POWER, "metabolic energy of the stride's two steps divided by "
                                   "their duration"),
    "metabolic_rate_calorimetry": (_NONDIM_POWER, "energy_rate through a 44 s first-order lag "
                                                  "(what indirect calorimetry measures)"),
}

#: The phase column (last).
PHASE = {"phase": ("-", "protocol phase at the stride's start (from the protocol's timing), "
                        "'ramp' between phases, 'fallen' once the walker has fallen")}

#: Records whose columns come first, in this order (the belts before the measures, then
#: the cost, the fall flag and the controller); the others' follow in declaration order.
_BEFORE_MEASURES = ("v_belt",)
_AFTER_MEASURES = ("J", "fallen", "p_good")


def _record_columns(record) -> dict:
    return {c.name: (record.unit if c.unit is None else c.unit, c.doc)
            for c in record.columns if c is not None}


def columns() -> dict:
    """``{column: (unit, description)}`` of ``strides.parquet`` (and of a sweep's parts), in
    the table's order, with the columns of every registered component's records."""
    declared = rec_mod.declared()
    out = dict(LEADING)
    for name in _BEFORE_MEASURES:
        out.update(_record_columns(declared[name]))
    out.update(MEASURES)
    for name in _AFTER_MEASURES:
        out.update(_record_columns(declared[name]))
    for name, record in declared.items():
        if name not in _BEFORE_MEASURES + _AFTER_MEASURES:
            out.update(_record_columns(record))
    out.update(PHASE)
    return out


#: Description of a sweep's grid-parameter columns.
GRID_COLUMN = ("as the parameter", "sweeps only: value of this swept parameter at the point "
                                   "(see `locad params`)")


#: Description of a per-participant parameter column (``--vary``, an experiment's
#: ``varied`` or learning-rate spread): named after the parameter, dotted names kept.
VARIED_COLUMN = ("as the parameter", "parameters drawn per participant (`--vary NAME=DIST`, "
                                     "[vary], an experiment's varied parameters or "
                                     "learning-rate spread): the participant's value of the "
                                     "parameter of this name (dotted names kept, e.g. "
                                     "`exo_periodic.phase`; see `locad params`); in a sweep "
                                     "whose grid also sets it, the grid's value is in "
                                     "`NAME_nominal`")


def column_metadata(columns_, varied=()) -> dict:
    """``{column: {"unit", "description"}}`` for ``columns_``; ``varied`` names the
    per-participant parameter columns; other unknown ones are grid columns."""
    known = columns()
    return {c: dict(zip(("unit", "description"), known.get(
        c, VARIED_COLUMN if c in varied else GRID_COLUMN))) for c in columns_}


def columns_markdown() -> str:
    """The columns page (docs/COLUMNS.md), generated from :func:`columns`."""
    lines = ["# Columns of `strides.parquet`", "",
             "Generated by `python -m locad_jax.workflows.table > docs/COLUMNS.md` (a test "
             "checks it is current). The same units and descriptions are in each Parquet "
             "file's schema metadata (key `locad.columns`, JSON) and in each field's metadata. "
             "Units: leg length L, body mass M, time sqrt(L/g) (docs/MODEL.md, \"Units\"). "
             "Columns of a component's records come from the component's declarations: a "
             "component registered by a user adds its own.", "",
             "| column | unit | description |", "|---|---|---|"]
    lines += [f"| `{c}` | {u} | {d} |" for c, (u, d) in columns().items()]
    lines += ["| *grid parameter* | " + " | ".join(GRID_COLUMN) + " |"]
    lines += ["| *varied parameter* | " + " | ".join(VARIED_COLUMN) + " |"]
    return "\n".join(lines) + "\n"


@functools.lru_cache(maxsize=None)
def _derived_fn(leg_length: float):
    import jax

    from . import measures

    return compiler.jit(jax.vmap(lambda r: measures.per_stride(r, leg_length)))


def population_table(records: dict, strides, protocol: Protocol | None = None,
                     leg_length: float = C.LEG_LENGTH):
    """Long table (pandas DataFrame) from population records of shape (P, R, ...).

    Columns (see :func:`columns`): participant, stride, time_s, the columns
    of the records given (v_belt1, v_belt2, cost, fallen, p_1..p_8 and any
    component's), the measures of :func:`locad_jax.workflows.measures.per_stride`
    and phase (when ``protocol`` is given). From a participant's fall on,
    every column but participant, stride, fallen and phase is NaN. A record's
    column may share memory with ``records``. The measures are computed in the
    runner's blocks of participants (:func:`locad_jax.workflows.blocks.block_index`),
    so a participant's numbers do not depend on the population size.
    """
    import jax
    import pandas as pd

    fields = ("theta_end", "v_belt", "stance_time", "step_energy", "step_time", "t_end")
    P, R = np.shape(records["J"])
    fn = _derived_fn(float(leg_length))
    parts = [jax.device_get(fn({k: np.asarray(records[k])[ix] for k in fields}))
             for ix in block_index(P)]
    derived = {k: np.concatenate([p[k] for p in parts])[:P] for k in parts[0]}
    fallen = np.asarray(records["fallen"], bool).reshape(-1)
    t_start = np.asarray(records["t_start"]).reshape(-1)
    cols = {
        "participant": np.repeat(np.arange(P), R),
        "stride": np.tile(np.asarray(strides).reshape(-1)[:R], P),
        "time_s": t_start * C.time_unit(leg_length),
    }
    for k, v in derived.items():
        cols[k] = np.asarray(v).reshape(-1)
    declared = rec_mod.declared()
    for name, value in records.items():
        record = declared.get(name)
        if record is None or not record.columns or name == "fallen":
            continue
        a = np.asarray(value)
        entries = [a] if not record.shape else [a[..., j] for j in range(record.shape[-1])]
        for column, v in zip(record.columns, entries):
            if column is not None:
                # a view where the entry is one contiguous plane (the runner's records)
                cols[column.name] = np.asarray(v, np.float64).reshape(-1)
    if fallen.any():
        for k in cols:
            if k not in ("participant", "stride"):
                cols[k] = np.where(fallen, np.nan, cols[k])
    cols["fallen"] = fallen.copy()
    known = columns()
    order = [c for c in known if c in cols] + [c for c in cols if c not in known]
    # every column is an array of its own: kept as it is (not copied into one block per
    # type, which took longer than building the columns)
    df = pd.DataFrame({c: cols[c] for c in order}, copy=False)
    if protocol is not None:
        codes, labels = phase_codes(protocol, t_start)
        codes[fallen] = len(labels)
        df["phase"] = _strings(codes, labels + ["fallen"])
    return df


def run_shape(df) -> tuple | None:
    """``(participants, strides)`` where ``df`` is laid out as a run's table (its
    participants in order, each with the same increasing strides), so that each column
    reshapes to a (participants, strides) array; None otherwise."""
    s, p = df["stride"].to_numpy(), df["participant"].to_numpy()
    if not len(s):
        return None
    n_part = int(np.count_nonzero(p[1:] != p[:-1])) + 1
    n = len(s) // n_part
    if n_part * n != len(s) or not np.all(p[1:] >= p[:-1]) or not np.all(
            s[1:n] > s[:n - 1]) or not (s.reshape(n_part, n) == s[:n]).all():
        return None
    return n_part, n


def _strings(codes, labels):
    """``labels[codes]`` as pandas' default string column, decoded by pyarrow (a few
    labels repeated over millions of rows: no Python string per row where pandas'
    strings are pyarrow's)."""
    import pandas as pd
    import pyarrow as pa

    dtype = pd.Series(["x"]).dtype
    if getattr(dtype, "storage", None) != "pyarrow":
        return np.asarray(labels, dtype=object)[codes]
    arr = pa.DictionaryArray.from_arrays(pa.array(codes), pa.array(labels, pa.string()))
    return pd.array(arr.cast(pa.large_string()), dtype=dtype)


if __name__ == "__main__":
    print(columns_markdown(), end="")
