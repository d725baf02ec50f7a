"""A run: `launch` decides what a command runs (new run, resume, evaluation, recording) and builds an
`experiment.Experiment`, whose loop collects, updates, evaluates and checkpoints (`checkpoint`), with its
budget schedules (`schedule`), stop signals (`signals`), progress line (`progress`), RNG states (`state`)
and the nan / inf guard (`nonfinite`)."""
