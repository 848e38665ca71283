import json

import pandas as pd
import pytest

from locad_jax.workflows import runner
from locad_jax.workflows import sweep

SPEC = """
experiment = "tied-speed-changes"
participants = 3
seed = 2
strides = 40
[grid]
learning_rate = [0.0, 2.4e-4]
"""


@pytest.fixture
def spec(tmp_path):
    p = tmp_path / "spec.toml"
    p.write_text(SPEC)
    return p


def _sorted(df):
    return df.sort_values(["point", "participant", "stride"]).reset_index(drop=True)


def test_chunk_size_does_not_change_numbers_and_resume_loses_nothing(spec, tmp_path, monkeypatch):
    a = _sorted(sweep.load(sweep.run_sweep(spec, tmp_path / "a", False, chunk_rows=6) and
                           tmp_path / "a"))
    b = _sorted(sweep.load(sweep.run_sweep(spec, tmp_path / "b", False, chunk_rows=4) and
                           tmp_path / "b"))
    assert len(a) == 2 * 3 * 40
    assert set(a.columns) >= {"point", "learning_rate", "participant", "stride", "cost"}
    # Chunks of 6 and 4 rows all run as 16-row blocks (workflows/blocks.py): the same
    # program per row, so equal bits are expected; 1e-12 is a loose bound on rounding.
    pd.testing.assert_frame_equal(a, b, check_exact=False, rtol=1e-12)
    # Interrupt after the first chunk, then resume.
    real = runner.run_population
    calls = {"n": 0}

    def flaky(*args, **kw):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(*args, **kw)

    monkeypatch.setattr(runner, "run_population", flaky)
    with pytest.raises(KeyboardInterrupt):
        sweep.run_sweep(spec, tmp_path / "c", False, chunk_rows=2)
    man = json.loads((tmp_path / "c" / "manifest.json").read_text())
    assert list(man["chunks"]) == ["0"]
    assert len(list((tmp_path / "c" / "strides").glob("part-*.parquet"))) == 1
    assert not list((tmp_path / "c" / "strides").glob(".tmp*"))
    monkeypatch.setattr(runner, "run_population", real)
    sweep.run_sweep(spec, tmp_path / "c", False, chunk_rows=2)
    c = _sorted(sweep.load(tmp_path / "c"))
    # Chunks of 2 rows: the same 16-row block program (as above).
    pd.testing.assert_frame_equal(a, c, check_exact=False, rtol=1e-12)
    # Participant j shares its noise across points: before the learner's first fit
    # (stride 30) the two learning rates give identical strides, then they differ.
    early, late = a[a.stride < 30], a[a.stride > 31]
    pd.testing.assert_series_equal(early[early.point == 0].cost.reset_index(drop=True),
                                   early[early.point == 1].cost.reset_index(drop=True))
    assert (late[late.point == 0].cost.to_numpy() != late[late.point == 1].cost.to_numpy()).all()


def test_bad_specs_rejected(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('experiment = "classic-split-belt"\n[grid]\nlearnin_rate = [1]\n')
    with pytest.raises(ValueError, match="learnin_rate"):
        sweep.load_spec(p)
    p.write_text('experiment = "nope"\n[grid]\nlearning_rate = [1]\n')
    with pytest.raises(ValueError, match="nope"):
        sweep.load_spec(p)
    p.write_text('experiment = "classic-split-belt"\n')
    with pytest.raises(ValueError, match="grid"):
        sweep.load_spec(p)


def test_shipped_sweeps_are_valid():
    import glob
    import os

    files = sorted(glob.glob(os.path.join(os.path.dirname(__file__), "..", "sweeps", "*.toml")))
    assert len(files) >= 4
    for f in files:
        spec = sweep.load_spec(f)
        assert spec["points"]


def test_device_sweep_is_one_program_for_every_chunking(tmp_path):
    """A point without the device runs the same program as the points with it, so its
    numbers do not depend on which rows share its chunk."""
    p = tmp_path / "exo.toml"
    p.write_text('experiment = "exo-positive"\nparticipants = 2\nstrides = 8\n[grid]\n'
                 '"exo.magnitude" = [0.0, 0.2]\n"exo.start_time" = [0.0]\n')
    a = _sorted(sweep.load(sweep.run_sweep(p, tmp_path / "a", False, chunk_rows=1)
                           and tmp_path / "a"))
    b = _sorted(sweep.load(sweep.run_sweep(p, tmp_path / "b", False, chunk_rows=4)
                           and tmp_path / "b"))
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    on, off = a[a["exo.magnitude"] == 0.2], a[a["exo.magnitude"] == 0.0]
    assert (on.stride_frequency_hz.dropna().to_numpy()
            != off.stride_frequency_hz.dropna().to_numpy()).all()


def test_chunks_are_sized_for_the_large_blocks_of_every_device():
    from locad_jax.workflows.blocks import LARGE_ROWS

    # The follow-up's grid (2,161 strides) and the classic protocol in the default budget:
    # two devices' large blocks per chunk, so no chunk falls back to the small blocks.
    budget = sweep.MEMORY_BUDGET_MB
    assert sweep.rows_per_chunk(2161, budget, devices=2) == 2 * LARGE_ROWS
    assert sweep.rows_per_chunk(3950, budget, devices=2) == 2 * LARGE_ROWS   # the classic
    assert sweep.rows_per_chunk(2161, budget, devices=1) % LARGE_ROWS == 0
    assert sweep.rows_per_chunk(2161, 600, devices=2) == LARGE_ROWS   # budget for one only
    assert sweep.rows_per_chunk(2161, 300, devices=2) < LARGE_ROWS    # for none
    assert sweep.rows_per_chunk(40, budget, devices=2) == 4096        # the cap
    assert sweep.rows_per_chunk(100_000, 10) == 1


def test_later_chunks_compile_nothing_whatever_their_points(tmp_path):
    """Every chunk builds its population from arrays of one shape: a chunk whose rows
    split over its points differently from the first chunk's compiles no program."""
    import jax

    p = tmp_path / "s.toml"
    p.write_text('experiment = "tied-speed-changes"\nparticipants = 5\nstrides = 10\n'
                 '[grid]\nlearning_rate = [0.0, 1e-4, 2.4e-4]\n')
    spec = sweep.load_spec(p)
    fp, out = sweep._fingerprint(spec), str(tmp_path / "out")
    (tmp_path / "out" / "strides").mkdir(parents=True)
    # Chunks of 4 rows: points 0 (rows 0-3), 0 and 1 (4 | 5-7), 1 and 2 (8-9 | 10-11), ...
    sweep.run_chunk(spec, str(tmp_path), fp, 0, 4, out)
    compiled = []

    def on_event(event, duration, **kw):
        if event.endswith("backend_compile_duration"):
            compiled.append(event)

    jax.monitoring.register_event_duration_secs_listener(on_event)
    try:
        for c in (1, 2, 3):
            sweep.run_chunk(spec, str(tmp_path), fp, c, 4, out)
    finally:
        jax.monitoring.unregister_event_duration_listener(on_event)
    assert compiled == []
