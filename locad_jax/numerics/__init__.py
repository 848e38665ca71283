"""Numerics the model needs and nothing of the model: compilation options, work only where
needed under ``vmap``, small solves, safe and relaxed elementary functions."""
