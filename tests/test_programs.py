"""The cache of compiled programs (``locad_jax.numerics.programs``): a program loaded from
it computes the traced program's bits, a later process finds it by its key, and a user's
component is never cached."""

import dataclasses
import os
import subprocess
import sys

import jax
import numpy as np
import pandas as pd
import pytest

import locad_jax as lj
from locad_jax.numerics import programs

SCHEDULE = lj.make_schedule([[0.0, -0.35, -0.35], [30.0, -0.35, -0.35], [31.0, -0.5, -0.25]])
CONFIG = lj.Config(n_strides=40, record=("J", "p_good", "fallen"))


def _run(config=CONFIG, n=16):
    return lj.simulate_population(lj.participant_keys(0, n), lj.Params(), SCHEDULE, config)


def _same(a, b):
    return all(np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True)
               for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)))


@pytest.fixture
def cache(tmp_path):
    programs.use(str(tmp_path))
    programs.clear()
    yield tmp_path
    programs.use(None)
    programs.clear()


def test_the_cache_is_off_unless_a_folder_is_named():
    assert programs.folder() is None


def test_a_loaded_program_computes_the_traced_program_s_bits(cache, monkeypatch):
    traced = jax.device_get(_run())          # the cache is on: compiled, stored, run
    assert len(os.listdir(cache)) == 1
    programs.use(None)
    assert _same(traced, jax.device_get(_run()))              # the plain jit
    programs.use(str(cache))
    programs.clear()                          # as a new process: load from the folder

    def no_compile(*args):
        raise AssertionError("compiled although the program was in the cache")

    monkeypatch.setattr(programs, "_compile", no_compile)
    assert _same(traced, jax.device_get(_run()))
    assert len(os.listdir(cache)) == 1


def test_another_configuration_or_shape_is_another_program(cache):
    x = lj.participant_keys(0, 16)
    static = {"config": CONFIG}
    k = programs.key("population", (x,), static)
    assert k == programs.key("population", (lj.participant_keys(5, 16),), static)
    assert k != programs.key("population", (lj.participant_keys(0, 24),), static)
    assert k != programs.key("population", (x,), {"config": CONFIG.replace(n_strides=41)})
    assert k != programs.key("other", (x,), static)


def test_an_unreadable_entry_is_compiled_again_and_replaced(cache):
    reference = jax.device_get(_run())
    (entry,) = os.listdir(cache)
    with open(cache / entry, "wb") as f:
        f.write(b"partly written")
    programs.clear()
    assert _same(reference, jax.device_get(_run()))
    assert os.path.getsize(cache / entry) > 1000


def _two_entries(cache):
    """Store the 40-stride program and a 41-stride one: (reference bits, their entries)."""
    reference = jax.device_get(_run())
    (forty,) = os.listdir(cache)
    jax.device_get(_run(CONFIG.replace(n_strides=41)))
    (forty_one,) = set(os.listdir(cache)) - {forty}
    programs.clear()                           # as a new process
    return reference, cache / forty, cache / forty_one


def test_the_entry_used_most_recently_is_loaded_ahead_and_taken_by_its_call(cache, monkeypatch):
    reference, forty, forty_one = _two_entries(cache)
    os.utime(forty_one, (1000, 1000))
    programs.load_recent("population")
    assert programs._EARLY[0] == str(forty)

    def no_load(*args):
        raise AssertionError("loaded or compiled again although it was loaded ahead")

    monkeypatch.setattr(programs, "_load", no_load)
    monkeypatch.setattr(programs, "_compile", no_load)     # not the fallback either
    assert _same(reference, jax.device_get(_run()))
    assert programs._EARLY == [None, None]
    programs.load_recent("population")          # loaded in this process already: nothing
    assert programs._EARLY == [None, None]


def test_a_command_s_prologue_starts_loading_its_program(tmp_path, monkeypatch):
    """``locad run`` names its program to :func:`locad_jax.cli.commands.start`, which starts
    loading the entry used last as soon as the cache is set up (before the command's own
    imports and rows)."""
    import argparse

    from locad_jax.cli import commands

    entry = tmp_path / "locad_jax" / "programs" / "population-0123.pkl"
    entry.parent.mkdir(parents=True)
    entry.write_bytes(b"not a program")          # its load fails in the thread: not awaited
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setenv("LOCAD_NO_COMPILE_CACHE", "0")
    args = argparse.Namespace(out=str(tmp_path / "out"), no_compile_cache=False, devices=None)
    kept = {k: jax.config.values[k] for k in ("jax_compilation_cache_dir",
                                              "jax_persistent_cache_min_compile_time_secs")}
    try:
        commands.start(args, "run", program="population")
        assert programs._EARLY[0] == str(entry)
    finally:
        programs.use(None)
        programs._EARLY[:] = [None, None]
        for k, v in kept.items():
            jax.config.update(k, v)


def test_an_entry_loaded_ahead_for_another_call_is_forgotten(cache):
    reference, forty, forty_one = _two_entries(cache)
    os.utime(forty, (1000, 1000))
    programs.load_recent("population")
    assert programs._EARLY[0] == str(forty_one)
    assert _same(reference, jax.device_get(_run()))
    assert programs._EARLY == [None, None]


def test_the_entries_used_least_recently_go_first(tmp_path):
    for i, name in enumerate(("old.pkl", "used.pkl", "new.pkl")):
        (tmp_path / name).write_bytes(b"x" * 100)
        os.utime(tmp_path / name, (1000 + i, 1000 + i))
    os.utime(tmp_path / "used.pkl", (2000, 2000))          # loaded since: recent
    programs.trim(str(tmp_path), max_bytes=250)
    assert sorted(os.listdir(tmp_path)) == ["new.pkl", "used.pkl"]


def test_a_user_s_component_is_never_cached(cache):
    mine = dataclasses.replace(lj.registry.get("velocity_noise"), name="my_sensing")
    lj.register(mine)
    try:
        _run(CONFIG.replace(sensing="my_sensing"))
    finally:
        lj.registry.unregister("my_sensing")
    assert os.listdir(cache) == []


@pytest.mark.slow   # four processes, three compiles of the 1,024-row program
def test_a_later_process_loads_the_program_and_writes_the_same_table(tmp_path):
    """``locad run`` of 1,024 participants on two devices (the runner's 512-row program):
    first with JAX's persistent cache alone (its entry for the program is then there: an
    executable loaded from it and serialized again lacks kernels), then twice with both
    caches (the first compiles and stores the program, the second loads it: no new entry,
    the entry not rewritten) and once with none: the same table, bitwise."""
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache"), "LOCAD_NO_COMPILE_CACHE": "0"}
    folder = tmp_path / "cache" / "locad_jax" / "programs"
    jax_only = ("import runpy, sys; from locad_jax.numerics import programs; "
                "programs.use = lambda folder: None; sys.argv = ['locad'] + sys.argv[1:]; "
                "runpy.run_module('locad_jax.cli', run_name='__main__')")
    tables = []
    for i, (start, flag) in enumerate(((["-c", jax_only], []), (["-m", "locad_jax.cli"], []),
                                       (["-m", "locad_jax.cli"], []),
                                       (["-m", "locad_jax.cli"], ["--no-compile-cache"]))):
        out = tmp_path / f"run{i}"
        subprocess.run([sys.executable, *start, "run", "classic-split-belt", "--participants",
                        "1024", "--strides", "40", "--devices", "2", "--quiet", "--out",
                        str(out), *flag], env=env, check=True, capture_output=True)
        tables.append(pd.read_parquet(out / "strides.parquet"))
        if i == 0:
            assert not folder.exists()
        if i == 1:
            entries = {p: (os.stat(folder / p).st_ino, (folder / p).read_bytes())
                       for p in os.listdir(folder)}
            assert len(entries) == 1
    # the same file (a rewrite replaces it by a new one), the same bytes
    assert {p: (os.stat(folder / p).st_ino, (folder / p).read_bytes())
            for p in os.listdir(folder)} == entries
    for t in tables[1:]:
        pd.testing.assert_frame_equal(tables[0], t, check_exact=True)
