"""Per-stride tables of a population run (one row per participant and stride)."""

import jax
import numpy as np
import pandas as pd

from . import constants as C
from . import measures
from .protocols import Protocol, phase_labels

#: Records a table needs.
TABLE_RECORDS = ("t_start", "t_end", "v_belt", "J", "f_energy", "theta_end", "stance_time",
                 "step_energy", "step_time", "p_good", "fallen")


def population_table(records: dict, strides, protocol: Protocol | None = None,
                     leg_length: float = C.LEG_LENGTH) -> pd.DataFrame:
    """Long table from population records of shape (P, R, ...).

    Columns: participant, stride, time_s, v_belt1, v_belt2, the measures of
    :func:`locad_jax.measures.per_stride`, cost (J), fallen, p_1..p_8 and
    phase (when ``protocol`` is given).
    """
    derived = jax.vmap(lambda r: measures.per_stride(r, leg_length))(
        {k: records[k] for k in ("theta_end", "v_belt", "stance_time", "step_energy",
                                 "step_time", "t_end")})
    P, R = np.shape(records["J"])
    tu = C.time_unit(leg_length)
    cols = {
        "participant": np.repeat(np.arange(P), R),
        "stride": np.tile(np.asarray(strides).reshape(-1)[:R], P),
        "time_s": np.asarray(records["t_start"]).reshape(-1) * tu,
        "v_belt1": np.asarray(records["v_belt"])[..., 0].reshape(-1),
        "v_belt2": np.asarray(records["v_belt"])[..., 1].reshape(-1),
    }
    for k, v in derived.items():
        cols[k] = np.asarray(v).reshape(-1)
    cols["cost"] = np.asarray(records["J"]).reshape(-1)
    cols["fallen"] = np.asarray(records["fallen"]).reshape(-1)
    p = np.asarray(records["p_good"]).reshape(P * R, 8)
    for j in range(8):
        cols[f"p_{j + 1}"] = p[:, j]
    df = pd.DataFrame(cols)
    if protocol is not None:
        df["phase"] = phase_labels(protocol, np.asarray(records["t_start"]).reshape(-1))
    return df
