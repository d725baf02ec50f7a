"""Writes tests/fixtures/checkpoint_v<N>: a tiny DQN run on CartPole whose checkpoint has the format of the
code that runs this script (N: its checkpoint format version; checkpoint_v1 was written by format 1's code:
meta.json without a format key, buffers as buffer.json + <i>.bin). An existing fixture is never replaced.

The run is 256 frames of 4 envs with a 200-transition buffer (it has wrapped), one checkpoint kept. Later
versions of unified must resume this run folder, or convert it in one documented step
(tests/loop/test_checkpoint_format.py).

    .venv/bin/python scripts/make_checkpoint_fixture.py            # writes tests/fixtures/checkpoint_v<N>
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from unified.config.schemas import compose_config  # noqa: E402
from unified.loop.checkpoint import CHECKPOINT_FORMAT  # noqa: E402
from unified.loop.launch import run_experiment  # noqa: E402

FIXTURE = ROOT / "tests" / "fixtures" / f"checkpoint_v{CHECKPOINT_FORMAT['format_version']}"

OVERRIDES = [
    "env=cartpole",
    "algo=dqn",
    "env.num_envs=4",
    "algo.steps_per_batch=16",
    "algo.learning_starts=64",
    "algo.buffer_size=200",
    "algo.batch_size=16",
    "train.frames=256",
    "checkpoint.every=128",
    "checkpoint.every_seconds=null",
    "checkpoint.keep=1",
    "eval.every=0",
    "metrics.window=16",
    "progress=none",
    "seed=7",
]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=FIXTURE, help="the run folder to write (a new one)")
    args = parser.parse_args(argv)
    if args.out.exists():
        sys.exit(f"make_checkpoint_fixture: {args.out} exists (fixtures are never replaced); pass --out NEW_FOLDER")
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        run_experiment(compose_config(OVERRIDES), run_dir, overrides=OVERRIDES)
        shutil.rmtree(run_dir / ".hydra", ignore_errors=True)
        shutil.copytree(run_dir, args.out)
    size = sum(p.stat().st_size for p in args.out.rglob("*") if p.is_file())
    print(f"wrote {args.out} ({size} bytes)")


if __name__ == "__main__":
    main()
