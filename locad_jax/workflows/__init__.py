"""From experiments to files: protocols and experiments as data, population runs in
blocks and chunks, tables and their columns, figures, sweeps (on Dask too), theory
comparisons and fits. Imports JAX, pandas and matplotlib only where it simulates or draws."""
