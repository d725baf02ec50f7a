"""Demonstration datasets: written by `mode=record`, read by the imitation-learning algorithms.

A dataset is one folder (docs/datasets.md has the layout and why it was chosen):

    dataset/
      dataset.json   what it is: format version, env, demonstrator, specs, sizes, field list
      stats.json     the thesis's dataset statistics (Tables 4, 7, 9), per episode and per window
      stats.md       the same as a Markdown table, with the thesis's row where it has one
      data/          a TensorDict memory-mapped folder (`TensorDict.memmap`): one raw file per
                     field (`observation.memmap`, `next/reward.memmap`, ...), no pickle

Rows are transitions, flat `[frames]`, stream-major: env copy k of the N recorded in parallel
holds rows k*T .. (k+1)*T-1, in time order, so every episode is a contiguous run of rows.
Writes go to a hidden temporary folder that is renamed into place when complete; an existing
dataset is never replaced. Loading reads raw arrays only (`allow_pickle=False`) and checks every
file's size against dataset.json first, so a truncated or hand-edited dataset is refused with one
line instead of being read as garbage.

Modules: format (the format's names and the statistics), writer (`record_demonstrations`,
`DatasetWriter`), loader (`load_dataset`, `Demonstrations`), minari (`export_minari`).
"""

from unified.datasets.format import (
    DATA,
    DATASET_DIR,
    EPISODE_KEY,
    FORMAT,
    INFO,
    STATS_JSON,
    STATS_MD,
    TRANSITION_KEYS,
    VERSION,
    describe_action_spec,
    describe_observation,
    statistics,
    statistics_table,
)
from unified.datasets.loader import IN_MEMORY_BYTES, Demonstrations, find_dataset, load_dataset
from unified.datasets.minari import export_minari
from unified.datasets.writer import CHUNK_BYTES, DatasetWriter, record_demonstrations

__all__ = [
    "FORMAT",
    "VERSION",
    "DATASET_DIR",
    "INFO",
    "STATS_JSON",
    "STATS_MD",
    "DATA",
    "TRANSITION_KEYS",
    "EPISODE_KEY",
    "describe_action_spec",
    "describe_observation",
    "statistics",
    "statistics_table",
    "DatasetWriter",
    "CHUNK_BYTES",
    "record_demonstrations",
    "IN_MEMORY_BYTES",
    "Demonstrations",
    "find_dataset",
    "load_dataset",
    "export_minari",
]
