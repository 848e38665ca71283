"""The claims atlas (`locad claims`, issue 13): the grid spec, the per-experiment sweep
specs it writes, the evaluation of claims on tables, the summary and heat maps, and
(slow) a tiny atlas end to end."""

import os

import numpy as np
import pandas as pd
import pytest

from locad_jax import cli
from locad_jax.workflows import sweep
from locad_jax.analysis import claims, report

GRID = """
participants = 3
seed = 0
strides = 400
claims = ["perturbation size"]
[grid]
learning_rate = [1.2e-4, 2.4e-4]
"""


def test_claims_cover_table_s1_and_the_phenomena():
    names = [c.comparison for c in claims.CLAIMS]
    assert names[:14] == [r.comparison for r in report.ROWS] and len(report.ROWS) == 14
    assert any("positive late asymmetry" in n for n in names)
    assert any("de-adaptation faster" in n for n in names)
    assert any(n.startswith("savings: SLA over the first 30") for n in names)
    assert len(set(names)) == len(names)


def test_default_grid_and_errors(tmp_path):
    spec = claims.load_grid(claims.grid_path("claims-coarse"))
    specs = claims.sweep_specs(spec, claims.select(spec))
    assert len(specs) == 18                                  # every group of every claim
    s, points = specs["interference-tatbta"]
    assert len(points) == 8 and s["participants"] == 8 and "strides" not in s
    # "default" keeps the experiment's own variation: the point has no vary entry.
    assert sum("vary.learning_rate" in p for p in s["point"]) == 4
    p = tmp_path / "g.toml"
    for text, match in [("bogus = 1\n" + GRID, "unknown key 'bogus'"),
                        (GRID + "bogus = [1]\n", "unknown grid parameter 'bogus'"),
                        (GRID + '"vary.bogus" = [1]\n', "grid parameter bogus: unknown"),
                        (GRID.replace('claims = ["perturbation size"]', 'claims = ["zzz"]'),
                         "no claim starts with 'zzz'"),
                        (GRID.replace("[grid]\nlearning_rate = [1.2e-4, 2.4e-4]", ""),
                         r"exactly one of \[grid\] or \[\[point\]\]")]:
        p.write_text(text)
        with pytest.raises(ValueError, match=match):
            claims.load_grid(p)


def test_written_sweep_specs_read_back(tmp_path):
    p = tmp_path / "g.toml"
    p.write_text(GRID.replace("[grid]", '[vary]\nexploration = "lognormal:0.2"\n[grid]')
                 + '"vary.learning_rate" = ["default", 0.5]\n')
    spec = claims.load_grid(p)
    specs = claims.sweep_specs(spec, claims.select(spec), participants=4)
    assert list(specs) == ["leech-large", "leech-small"]
    s, points = specs["leech-large"]
    path = tmp_path / "leech-large.toml"
    path.write_text(claims._toml(s))
    back = sweep.load_spec(path)
    assert back["participants"] == 4 and back["strides"] == 400
    assert back["vary"] == {"exploration": "lognormal:0.2"}
    assert back["points"] == [{"learning_rate": 1.2e-4}, {"learning_rate": 1.2e-4,
                                                          "vary.learning_rate": 0.5},
                              {"learning_rate": 2.4e-4}, {"learning_rate": 2.4e-4,
                                                          "vary.learning_rate": 0.5}]
    assert len(points) == 4 and points[0]["vary.learning_rate"] == "default"


def _tables(shift):
    """Synthetic leech tables: the large split's initial transient bigger by ``shift``."""
    rng = np.random.default_rng(0)
    out = {}
    for name, base in (("leech-large", shift), ("leech-small", 0.0)):
        rows = []
        for j in range(6):
            sla = np.r_[np.zeros(10), base + 0.01 * rng.normal() - 0.1 * np.ones(60)]
            rows.append(pd.DataFrame({"participant": j, "stride": np.arange(70),
                                      "phase": ["baseline"] * 10 + ["adaptation 1"] * 60,
                                      "step_length_asymmetry": sla}))
        out[name] = pd.concat(rows, ignore_index=True)
    return out


def test_evaluate_finds_directions_and_missing_phases():
    row = next(c for c in claims.CLAIMS if c.comparison.startswith("perturbation size: more"))
    assert claims._evaluate(row, _tables(0.05))["found_direction"] == "a > b"
    # one-tailed (paper: a > b): the opposite difference is not significant
    assert claims._evaluate(row, _tables(-0.05))["found_direction"] == "no significant difference"
    t = _tables(0.05)
    t["leech-large"] = t["leech-large"][t["leech-large"].phase == "baseline"]
    got = claims._evaluate(row, t)
    assert got["found_direction"] == "insufficient data" and not got["agrees"]
    assert "adaptation 1" in got["error"]


def test_summary_and_heat_maps(tmp_path):
    recs = []
    for lr in (1e-4, 2e-4):
        for cv in ("default", 0.5):
            for noise in (1e-4, 1e-2):
                for claim, agrees in (("always", True), ("never", False),
                                      ("half", lr == 1e-4)):
                    recs.append({"claim": claim, "learning_rate": lr, "vary.learning_rate": cv,
                                 "energy_noise_mult": noise, "figure": "Fig. x",
                                 "paper_direction": "a > b",
                                 "found_direction": "a > b" if agrees else "a < b",
                                 "p_value": 0.01, "agrees": agrees})
    recs.append({**recs[0], "claim": "nodata", "found_direction": "insufficient data",
                 "agrees": False})
    table = pd.DataFrame(recs)
    grid = ["learning_rate", "vary.learning_rate", "energy_noise_mult"]
    s = claims.summary(table, grid)
    assert (s["everywhere"], s["in part"], s["nowhere"], s["no data"]) == (
        ["always"], ["half"], ["never"], ["nodata"])
    paths = claims.heat_maps(table, grid, str(tmp_path))
    assert len(paths) == 4 and all(os.path.getsize(p) > 2000 for p in paths)
    assert os.path.basename(paths[0]) == "claim-always.png"
    (tmp_path / "one").mkdir()
    sub = table[(table["vary.learning_rate"] == "default") & (table.energy_noise_mult == 1e-4)]
    one = claims.heat_maps(sub.drop(columns=grid[1:]), grid[:1], str(tmp_path / "one"))
    assert len(one) == 4


def test_command_errors_before_running(tmp_path, capsys):
    p = tmp_path / "g.toml"
    p.write_text(GRID)
    assert cli.main(["claims", "--grid", str(p), "--participants", "2", "--out",
                     str(tmp_path / "o")]) == 2
    assert "at least 3" in capsys.readouterr().err
    assert cli.main(["claims", "--grid", "no-such-grid", "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()
    assert cli.main(["claims", "--grid", str(p), "--done-only", "--out",
                     str(tmp_path / "o")]) == 2
    assert "no claim has all its sweeps complete" in capsys.readouterr().err


@pytest.mark.slow
def test_tiny_atlas_end_to_end_and_resume(tmp_path, capsys):
    p = tmp_path / "g.toml"
    p.write_text(GRID + '"vary.learning_rate" = [0.5]\n')
    out = tmp_path / "atlas"
    assert cli.main(["claims", "--grid", str(p), "--out", str(out), "--quiet"]) == 0
    table = pd.read_csv(out / "claims.csv")
    assert list(table.columns[:3]) == ["claim", "learning_rate", "vary.learning_rate"]
    assert {"found_direction", "p_value", "agrees"} <= set(table.columns)
    assert len(table) == 2 * 2                                  # 2 claims x 2 points
    assert set(table.claim) == {r.comparison for r in report.ROWS
                                if r.comparison.startswith("perturbation size")}
    # At 400 strides the larger split's larger initial transient is already found.
    big = table[table.claim.str.startswith("perturbation size: larger")]
    assert (big.found_direction == "a > b").all() and (big.p_value < 0.05).all()
    pngs = sorted(f for f in os.listdir(out) if f.startswith("claim-") and f.endswith(".png"))
    assert len(pngs) == 2
    md = (out / "claims.md").read_text()
    assert "Claims atlas" in md and "perturbation size" in md
    assert "agrees everywhere" in capsys.readouterr().out
    # The groups ran as sweeps; a second call resumes (no chunk reruns) and agrees.
    man = out / "sweeps" / "leech-large" / "manifest.json"
    before = man.read_text()
    assert cli.main(["claims", "--grid", str(p), "--out", str(out), "--quiet"]) == 0
    assert man.read_text() == before
    pd.testing.assert_frame_equal(table, pd.read_csv(out / "claims.csv"))
    assert cli.main(["claims", "--grid", str(p), "--out", str(out), "--quiet",
                     "--done-only"]) == 0
    pd.testing.assert_frame_equal(table, pd.read_csv(out / "claims.csv"))
