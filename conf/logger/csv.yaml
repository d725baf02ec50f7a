# metrics.csv, eval.csv and updates.csv in the run folder (always written, whatever else is chosen).
# Several loggers at once: logger=[csv,rerun,tensorboard]; each option turns its own logger on.
name: csv
