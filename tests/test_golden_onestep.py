import os

import numpy as np
import pandas as pd
import pytest

from locad_jax.tools import reference, tolerances

TOL = tolerances.ONESTEP


@pytest.fixture(scope="module")
def replayed(ref_dir):
    path = os.path.join(ref_dir, "onestep.csv")
    return pd.read_csv(path), reference.replay_onestep(path)


def test_columns_and_order(replayed):
    exp, ours = replayed
    assert list(ours.columns) == ["case", "kind", *reference.ONESTEP_OUTPUTS, "fallen"]
    assert (ours["case"].to_numpy() == exp["case"].to_numpy()).all()


def test_fallen_matches_exactly(replayed):
    exp, ours = replayed
    assert exp["fallen"].any()
    assert (ours["fallen"].to_numpy() == exp["fallen"].to_numpy()).all()
    assert ours.loc[ours.fallen, list(reference.ONESTEP_OUTPUTS)].isna().all().all()


@pytest.mark.parametrize("kind", sorted(TOL))
def test_outputs_within_tolerance(replayed, kind):
    exp, ours = replayed
    rows = (exp["kind"] == kind) & ~exp["fallen"]
    assert rows.sum() > 0
    cols = list(reference.ONESTEP_OUTPUTS)
    err = (ours.loc[rows, cols] - exp.loc[rows, cols]).abs().max()
    assert err.max() <= TOL[kind], err.sort_values().tail(3)


def test_fallen_cases_do_not_disturb_batch(ref_dir, tmp_path):
    """The split cases alone, and mixed with copies of a fallen case, give the same outputs."""
    exp = pd.read_csv(os.path.join(ref_dir, "onestep.csv"))
    split = exp[exp.kind == "split"]
    fallen_row = split[split.fallen].iloc[[0]]
    mixed = pd.concat([split, fallen_row, fallen_row]).reset_index(drop=True)
    alone_path, mixed_path = tmp_path / "alone.csv", tmp_path / "mixed.csv"
    split[~split.fallen].to_csv(alone_path, index=False)
    mixed.to_csv(mixed_path, index=False)
    alone = reference.replay_onestep(alone_path)
    both = reference.replay_onestep(mixed_path)
    cols = list(reference.ONESTEP_OUTPUTS)
    keep = ~mixed.fallen.to_numpy()
    np.testing.assert_array_equal(both.loc[keep, cols].to_numpy(), alone[cols].to_numpy())
    assert both.fallen.sum() == mixed.fallen.sum()
