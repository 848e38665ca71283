site_name: locad_jax
site_description: Vectorised JAX simulator of the LocAd locomotor adaptation model
docs_dir: docs
site_dir: site
strict: true
nav:
  - Home: index.md
  - The model: MODEL.md
  - Architecture: ARCHITECTURE.md
  - Experiments and sweeps: EXPERIMENTS.md
  - Command line: CLI.md
  - Differentiable analysis: DIFFERENTIABLE.md
  - Fitting to lab data: FITTING.md
  - Report and claims atlas: REPORT.md
  - Performance: PERFORMANCE.md
  - Scaling: SCALING.md
  - Columns of strides.parquet: COLUMNS.md
  - Columns of compare.csv: COMPARE.md
  - Beyond the release:
      - Exoskeletons, delay, broad experience: beyond/exo.md
      - Periodic exoskeleton: beyond/periodic-exo.md
      - Foot mass: beyond/foot-mass.md
      - Rival theories: beyond/rival-theories.md
      - Explicit feedback: beyond/explicit-feedback.md
      - Gradient quality: beyond/gradient-quality.md
      - Claims atlas: beyond/claims-atlas.md
      - Safety (fall risk): beyond/safety.md
  - API reference: api.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              warn_missing_types: false
              returns_multiple_items: false
            show_source: false
            show_root_heading: true
            heading_level: 3
            members_order: source
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
