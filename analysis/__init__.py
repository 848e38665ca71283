"""Analysis of locad_jax runs: per-participant measures, fits, statistics, reports.

Apart from simulation: everything here consumes the per-stride tables
(``locad_jax.workflows.table.population_table``) or arrays of them.
"""
