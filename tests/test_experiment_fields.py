"""Experiment fields beyond the belt protocol: static config, per-participant draws,
extra records; and the stride_period column."""

import jax
import numpy as np
import pytest

from locad_jax.model import constants as C
from locad_jax.workflows import experiments as ex
from locad_jax.workflows import runner
from locad_jax import participant_keys

BASE = ex.get("exo-positive")


def test_varied_parameters_are_uniform_per_participant_and_reproducible():
    exp = BASE._replace(varied={"exo.start_time": (2.0, 5.0)})
    keys = participant_keys(0, 8)
    a, _ = exp.population(keys)
    b, _ = exp.population(participant_keys(0, 3))
    t = np.asarray(a.exo.start_time)
    assert t.shape == (8,) and np.all((t >= 2.0) & (t < 5.0)) and np.ptp(t) > 0.5
    np.testing.assert_array_equal(np.asarray(b.exo.start_time), t[:3])   # by key, not by size


def test_to_dict_round_trip_keeps_config_varied_and_records():
    exp = BASE._replace(config={"objective": "energy", "devices": ("exo",)},
                        varied={"exo.start_time": (2.0, 5.0)}, records=("fallen",),
                        settings={**BASE.settings, "gains": np.ones((2, 4)).tolist()})
    back = ex.Experiment.from_dict(exp.to_dict())
    assert back.config == exp.config and back.varied == exp.varied
    assert back.records == exp.records and back.settings["gains"] == exp.settings["gains"]


def test_toml_config_table_is_validated(tmp_path):
    body = 'name = "x"\nstrides = 5\n[config]\nobjective = "{}"\n[[phase]]\nseconds = 5\nv1 = 0.4\n'
    (tmp_path / "ok.toml").write_text(body.format("energy"))
    assert ex.load_toml(tmp_path / "ok.toml").config == {"objective": "energy"}
    (tmp_path / "bad.toml").write_text(body.format("nope"))
    with pytest.raises(ValueError, match=r"bad.toml: \[config\] config objective='nope'"):
        ex.load_toml(tmp_path / "bad.toml")


def test_experiment_config_reaches_the_simulation_and_stride_period_column():
    exp = ex.get("classic-split-belt")
    a = runner.run(exp, 2, n_strides=4)
    b = runner.run(exp._replace(config={"objective": "energy"}), 2, n_strides=4)
    ja, jb = a.records["J"], b.records["J"]
    # Default allclose (rtol 1e-5): lambda 0.75 against 1 moves J by 25% of the energy term.
    assert not np.allclose(ja, jb)   # energy plus symmetry vs energy alone
    df = a.table(exp.protocol)
    expect = a.records["step_time"].sum(axis=-1).reshape(-1) * C.time_unit(exp.protocol.leg_length)
    # Default rtol 1e-7: the same two-term sum times the time unit (rounding, ~eps).
    np.testing.assert_allclose(df["stride_period"].to_numpy(), expect)
    assert np.all((df["stride_period"] > 0.8) & (df["stride_period"] < 1.6))
