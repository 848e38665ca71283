"""Per-stride tables of a population run (one row per participant and stride).

:data:`COLUMNS` describes every column (unit and meaning); it is written into
each Parquet file's schema metadata (:func:`column_metadata`) and into
``docs/COLUMNS.md`` (:func:`columns_markdown`).
"""

import functools

import numpy as np

from . import compiler
from . import constants as C
from .protocols import Protocol, phase_labels

#: Records a table needs.
TABLE_RECORDS = ("t_start", "t_end", "v_belt", "J", "f_energy", "theta_end", "stance_time",
                 "step_energy", "step_time", "p_good", "fallen")

_NONDIM_POWER = "non-dim (M g^1.5 L^0.5)"
_STRIDE0 = ("; NaN at stride 0, whose first stance began before the simulation (its start "
            "time is unknown)")
_P = ["odd step: nominal end-of-stance leg angle theta_end", "odd step: nominal mid-stance "
      "angular speed omega", "odd step: nominal push-off impulse P", "even step: nominal "
      "end-of-stance leg angle theta_end", "even step: nominal mid-stance angular speed omega",
      "even step: nominal push-off impulse P", "even step: nominal mid-stance foot position y_n",
      "even step: nominal station-keeping integral S_n"]

#: ``{column: (unit, description)}`` of ``strides.parquet`` (and of a sweep's parts).
COLUMNS = {
    "point": ("-", "sweeps only: index of the grid point (its parameter values are columns "
                   "named after the parameters)"),
    "participant": ("-", "participant index j (0-based); its numbers depend only on the seed "
                         "and j"),
    "stride": ("-", "stride index (0-based); a stride runs from one mid-stance on belt 1 to "
                    "the next (an odd step ending on belt 2, then an even step ending on belt 1)"),
    "time_s": ("s", "time at the stride's start (mid-stance)"),
    "v_belt1": ("non-dim (sqrt(g L))", "belt 1 speed at the stride's start; negative (the "
                                       "belt moves backward): treadmill speed in m/s is "
                                       "-v_belt1 sqrt(g L)"),
    "v_belt2": ("non-dim (sqrt(g L))", "belt 2 speed at the stride's start, as v_belt1"),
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
    "cost": ("non-dim", "sensed performance objective J of the stride (energy and asymmetry "
                        "terms plus sensory noise): what the learner minimises"),
    "fallen": ("bool", "True from the stride the walker fell on (and after); there every other "
                       "column except participant and stride is NaN and phase is 'fallen'"),
    **{f"p_{j + 1}": ("non-dim", f"controller feedforward term {j + 1} after the stride's "
                                 f"update ({d})") for j, d in enumerate(_P)},
    "foot_mass_1": ("body masses", "foot-mass experiments: mass of foot 1 (swings in even steps, "
                                   "so its step is step_length_even) during the stride; the "
                                   "experiments load foot 1, so on their tied belts "
                                   "step_length_asymmetry and step_time_asymmetry are relative to "
                                   "the loaded leg, (loaded - unloaded)/(loaded + unloaded)"),
    "foot_mass_2": ("body masses", "foot-mass experiments: mass of foot 2 (swings in odd steps)"),
    "explicit_correction": ("leg lengths", "explicit-feedback experiments only: the explicit "
                            "module's change to the odd step's nominal step length (the even "
                            "step's gets minus it), gain x the previous stride's "
                            "step_length_asymmetry_belt1fast; 0 while it is off"),
    "impulse_phase": ("fraction of the stride", "periodic exoskeleton: the impulse's time after "
                      "the stride's first heel strike (end of the odd step's stance, the foot "
                      "landing on belt 2) as a fraction of the stride period, for the impulse "
                      "within half a stride of it, in [-0.5, 0.5); NaN where there is no "
                      "impulse"),
    "proprio_correction_1": ("non-dim (sqrt(g L)), belt speed magnitude", "observer "
                             "experiments: leg 1's proprioceptive correction dv_1 after the "
                             "stride (eqs. 10-11), belt 1's sensed speed magnitude minus the "
                             "common estimate: positive on the faster belt; the controller "
                             "sees omega - recalibration * dv_1"),
    "proprio_correction_2": ("non-dim (sqrt(g L)), belt speed magnitude", "as "
                             "proprio_correction_1, for leg 2 (belt 2)"),
    "common_speed_estimate": ("non-dim (sqrt(g L)), belt speed magnitude", "observer "
                              "experiments: the common belt-speed estimate v_common of eq. 11 "
                              "after the stride (positive: the treadmill's speed magnitude)"),
    "phase": ("-", "protocol phase at the stride's start (from the protocol's timing), 'ramp' "
                   "between phases, 'fallen' once the walker has fallen"),
}

#: Columns of optional records (an experiment's ``records``): ``{record: fn}`` with
#: ``fn(array (P, R, ...)) -> {column: (P, R) array}``; their units are in COLUMNS.
EXTRA_COLUMNS = {
    "foot_mass": lambda m: {"foot_mass_1": m[..., 0], "foot_mass_2": m[..., 1]},
    "explicit_correction": lambda a: {"explicit_correction": a[..., 0]},
    "impulse_phase": lambda a: {"impulse_phase": a},
    "proprio_correction": lambda a: {"proprio_correction_1": a[..., 0],
                                     "proprio_correction_2": a[..., 1]},
    "common_speed": lambda a: {"common_speed_estimate": a},
}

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


def column_metadata(columns, varied=()) -> dict:
    """``{column: {"unit", "description"}}`` for ``columns``; ``varied`` names the
    per-participant parameter columns; other unknown ones are grid columns."""
    return {c: dict(zip(("unit", "description"), COLUMNS.get(
        c, VARIED_COLUMN if c in varied else GRID_COLUMN))) for c in columns}


def columns_markdown() -> str:
    """The columns page (docs/COLUMNS.md), generated from :data:`COLUMNS`."""
    lines = ["# Columns of `strides.parquet`", "",
             "Generated by `python -c \"from locad_jax.table import columns_markdown; "
             "print(columns_markdown(), end='')\" > docs/COLUMNS.md` (a test checks it is "
             "current). The same units and descriptions are in each Parquet file's schema "
             "metadata (key `locad.columns`, JSON) and in each field's metadata. Units: leg "
             "length L, body mass M, time sqrt(L/g) (see the README's conventions).", "",
             "| column | unit | description |", "|---|---|---|"]
    lines += [f"| `{c}` | {u} | {d} |" for c, (u, d) in COLUMNS.items()]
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

    Columns (see :data:`COLUMNS`): participant, stride, time_s, v_belt1,
    v_belt2, the measures of :func:`locad_jax.measures.per_stride`, cost (J),
    fallen, p_1..p_8 and phase (when ``protocol`` is given). From a
    participant's fall on, every column but participant, stride, fallen and
    phase is NaN. The measures are computed in blocks of
    :data:`locad_jax.runner.BLOCK_ROWS` participants, so a participant's
    numbers do not depend on the population size.
    """
    import jax
    import pandas as pd

    from .runner import block_index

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
        "v_belt1": np.asarray(records["v_belt"])[..., 0].reshape(-1),
        "v_belt2": np.asarray(records["v_belt"])[..., 1].reshape(-1),
    }
    for k, v in derived.items():
        cols[k] = np.asarray(v).reshape(-1)
    for rec, fn in EXTRA_COLUMNS.items():
        if rec in records:
            for k, v in fn(np.asarray(records[rec])).items():
                cols[k] = np.asarray(v, float).reshape(-1)
    cols["cost"] = np.asarray(records["J"]).reshape(-1)
    p = np.asarray(records["p_good"]).reshape(P * R, 8)
    for j in range(8):
        cols[f"p_{j + 1}"] = p[:, j]
    for k in cols:
        if k not in ("participant", "stride"):
            cols[k] = np.where(fallen, np.nan, cols[k])
    cols["fallen"] = fallen
    order = [c for c in COLUMNS if c in cols] + [c for c in cols if c not in COLUMNS]
    df = pd.DataFrame({c: cols[c] for c in order})
    if protocol is not None:
        phase = np.full(P * R, "fallen", dtype=object)
        phase[~fallen] = phase_labels(protocol, t_start[~fallen])
        df["phase"] = phase
    return df
