"""Tools beside the model, one command each: ``python -m locad_jax.tools.bench``
(throughput), ``.bench_compile`` (compile time per experiment), ``.bench_gradients``
(gradient cost and quality), ``.fidelity`` (errors against the golden data);
:mod:`.reference` replays the golden-data formats, :mod:`.tolerances` holds their
tolerances."""
