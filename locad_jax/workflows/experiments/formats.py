"""The file formats a user writes: TOML experiments and sweep specs (Markdown).

The same text is printed by ``locad docs experiments`` / ``locad docs
sweeps`` (so an installed copy has it) and generated into docs/EXPERIMENTS.md
(:mod:`.docs`); the tests load and run each example.
"""

EXPERIMENT_FORMAT = '''\
## An experiment in TOML

```toml
name = "my-split"                # required
description = "one-minute split"
figure = "user"                  # shown by `locad run`
strides = 120                    # required: strides to simulate (>= 1)
ramp_s = 10                      # default ramp between phases, s (default 10)
speeds_in = "m/s"                # or "nondim" (the default, units of sqrt(g L))
leg_length = 0.95                # m, for converting s and m/s (default 0.95)
learning_rate_spread = 0.0       # per-participant learning rate alpha (1 + spread n)
allow_any_speed = false          # true: belt speeds outside 0.1-3 m/s are allowed

[config]                         # components by slot and switches (locad_jax.Config)
objective = "energy_symmetry"    # one of `locad components`, slot objective
devices = ["exo"]                # devices, pacing, commands: lists of names

[settings]                       # parameters by name (`locad params`)
learning_rate = 2e-4
exo = { magnitude = 0.0 }        # or "exo.magnitude" = 0.0

[vary]                           # per-participant distributions (below)
learning_rate = "lognormal:0.25"

[[phase]]                        # one or more, in order
seconds = 60                     # or minutes = 1
v1 = 1.1                         # belt 1: treadmill speed, positive
v2 = 1.1                         # belt 2 (default: v1)
label = "baseline"               # the table's phase names (default "")

[[phase]]
seconds = 60
v1 = 1.5
v2 = 0.75
label = "adaptation"
ramp_s = 5                       # ramp into this phase, s (default: ramp_s)
```

| key | unit | default | meaning |
|---|---|---|---|
| `name` | - | required | the experiment's name (output folder, figure) |
| `description`, `figure` | - | `""`, `"user"` | shown by `locad run` |
| `strides` | strides | required | strides to simulate, >= 1 (`--strides` overrides it) |
| `ramp_s` | s | 10 | linear ramp of the belts before each phase after the first |
| `speeds_in` | - | `"nondim"` | `"m/s"` or `"nondim"` (sqrt(g L), 3.05 m/s at L = 0.95 m) |
| `leg_length` | m | 0.95 | converts seconds and m/s to the model's units |
| `allow_any_speed` | - | false | allow belt speeds outside 0.1-3 m/s (zero, negative, running) |
| `learning_rate_spread` | - | 0 | the release's per-participant learning-rate spread |
| `imports` | - | `[]` | modules imported first (your own components), found next to the file |
| `[config]` | - | the defaults | the components selected by slot (`locad components`) |
| `[settings]` | each parameter's | the defaults | parameter values by name (`locad params`) |
| `[vary]` | - | none | per-participant distributions (below) |
| `[[phase]]` `seconds` / `minutes` | s / min | required | duration at constant speeds (>= 0; 0 only with a ramp into it: a gradual change) |
| `[[phase]]` `v1`, `v2` | `speeds_in` | `v2` = `v1` | treadmill speeds of belt 1 and belt 2 |
| `[[phase]]` `label` | - | `""` | the phase's name in the table and figure |
| `[[phase]]` `ramp_s` | s | `ramp_s` | the ramp into this phase |

Belt speeds are treadmill speeds as an experimenter sets them: positive (the
belt moves backward under the walker), 0.1 to 3 m/s unless `allow_any_speed
= true`; the model's sign convention (negative belt speeds, as the release
writes them and the table's `v_belt1`, `v_belt2` keep) is applied inside.
Belt 1 carries the odd steps' stance; when the belts differ, the step length
asymmetry is relative to the faster one. After the last phase the belts keep
its speeds: a run longer than its protocol says so in its summary.

Every key is checked when the file is read: an unknown key, a value of the
wrong type or outside its range, a phase without duration, a parameter set
for a component that is not selected, or a bad distribution gives one line
naming the file and the field (phases counted from 1). A phase labelled
`explicit-feedback` sets the window of the explicit-feedback module
(`explicit.t_on`, `explicit.t_off`). Labels only name phases: the measures
of sweeps and `locad compare` find the baseline, the perturbation and the
post stretch by belt speed (the first three stretches of unchanged speeds).

## Participants who differ

`--vary NAME=DIST` (repeatable; `locad run`, `locad report`, `locad sweep`),
`[vary]` in TOML experiments and sweep specs, and `"vary.NAME" = [...]` as a
sweep grid axis draw any scalar parameter per participant
(`locad_jax.workflows.variability`), centred on its value in the run:

| distribution | meaning |
|---|---|
| `lognormal:CV` | log-normal with mean at the nominal value, `s^2 = log(1 + CV^2)`; for parameters with range `[<= 0, inf]` |
| `normal:SD`, `normal:PCT%` | normal, SD in the parameter's unit or percent of the nominal; rejected for a parameter with a finite bound |
| `truncnormal:SD[:LO:HI]` | normal truncated to the parameter's range or to `[LO, HI]` inside it |
| `uniform:LO:HI` | uniform on `[LO, HI)` inside the parameter's range |
| `none` | no variation (removes an experiment's own) |

A participant's value depends only on the seed, its index and the
distribution (its own key stream, `locad_jax.population.streams`). Each
varied parameter becomes a column named after it (dotted names kept,
`exo.magnitude`); in a sweep whose grid also sets it, the grid's value is
`NAME_nominal`. A `learning_rate` distribution replaces the interference
experiments' 25% learning-rate spread.
'''

SWEEP_FORMAT = '''\
## Sweeps

`locad sweep NAME|SPEC.toml [--participants N] [--seed S] [--strides N]
[--out DIR] [--chunk-rows N] [--vary NAME=DIST] [--workers N | --scheduler
ADDRESS]` runs a grid of points (every `(point, participant)` pair is one row
of a population) in chunks sized to a memory budget, writes a Parquet dataset
(`strides/part-*.parquet`, the grid's values as columns), a `manifest.json`
and sensitivity figures; an interrupted sweep resumes where it stopped (with
the same options), and the numbers do not depend on the chunk size, bit for
bit. `--participants`, `--seed` and `--strides` replace the spec's values.
Shipped sweeps (`locad_jax.sweeps`): `learning-rate` (Fig. 4b), `memory-rate`
(4c), `sensory-noise` (4d), `feedback-gains` (Fig. 3, falls), `fall-risk-grid`
(the follow-up model's 20 x 20 grid x 50 trials x 3 speed differences x 3
fall-risk weights, a row per trial: docs/beyond/safety.md).

```toml
experiment = "classic-split-belt"  # required: a name, or a TOML experiment (relative to the spec)
name = "lr"                         # default: the file's name
description = "learning-rate sweep"
participants = 8                    # per point (default 8)
seed = 0                            # default 0
strides = 3950                      # default: the experiment's
record_every = 5                    # keep every k-th stride in the table (default 1)
memory_budget_mb = 2000             # sizes the chunks of rows (default 2000)
output = "strides"                  # or "summary": a row per trial (below)
summary_strides = 100               # "summary": means over the last strides (default 100)

[grid]                              # the product of these lists ...
learning_rate = [4e-5, 1.2e-4, 2.4e-4]
# experiment = ["safety-split-0.4", "safety-split-1.0"]  # an axis of experiments
"vary.learning_rate" = [0, 0.25]    # a distribution per point: a number is a log-normal CV
# ... or a list of points instead of [grid]:
# [[point]]
# learning_rate = 1e-4
# memory_rate = 0.02

[vary]                              # per-participant distributions at every point
exploration = "lognormal:0.1"
```

| key | unit | default | meaning |
|---|---|---|---|
| `experiment` | - | required | a built-in experiment or a TOML experiment file |
| `name`, `description` | - | the file's name, `""` | the sweep's name (output folder) |
| `participants` | - | 8 | participants per point (`--participants`) |
| `seed` | - | 0 | seed of the participants' noise (`--seed`) |
| `strides` | strides | the experiment's | strides simulated (`--strides`) |
| `record_every` | strides | 1 | keep every k-th stride in the table |
| `memory_budget_mb` | MB | 2000 | sizes the chunks of rows |
| `output` | - | `"strides"` | `"summary"`: a row per (point, participant): `fallen`, `fall_stride` (-1: none) and each numeric column's mean over the last `summary_strides` strides (NaN for a walker that fell); `locad sweep` then writes `cells.csv` (per point: `trials`, `fall_probability`, the survivors' means) and heat maps of the fall probability over the grid's last two axes |
| `summary_strides` | strides | 100 | strides averaged by `output = "summary"` |
| `[grid]` | each parameter's | - | lists whose product is the points |
| `[[point]]` | each parameter's | - | the points one by one (instead of `[grid]`) |
| `[vary]` | - | none | per-participant distributions at every point |

A grid may set any scalar parameter, `belt_noise_sd` (m/s, for
experiments with belt noise) and `experiment` (a list: an axis of experiments that
share their components, strides, records, leg length and phase timing; their belt
speeds and settings may differ); every value is checked against the parameter's
range, and against the experiment's components, before anything runs. The
sensitivity figures measure the first three stretches of unchanged belt
speeds (baseline, perturbation, post), whatever the phases are labelled.
Sweeps run on a Dask cluster unchanged ([Scaling](SCALING.md)).
'''
