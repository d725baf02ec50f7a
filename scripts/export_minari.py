"""Exports a dataset recorded on a gymnasium env (`unified-run env=gym env.id=ID mode=record ...`)
to Minari's format (needs the optional package: .venv/bin/pip install "minari[hdf5]").

    .venv/bin/python scripts/export_minari.py RECORD_RUN cartpole/ppo-expert-v0 [--out DIR] [--env-id ID]

Then `MINARI_DATASETS_PATH=DIR python -c "import minari; minari.load_dataset('cartpole/ppo-expert-v0')"`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from unified.common.errors import UserError  # noqa: E402
from unified.datasets import export_minari  # noqa: E402


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", help="a dataset folder written by mode=record, or its run folder")
    parser.add_argument("dataset_id", help='the Minari id, "NAMESPACE/NAME-vVERSION", e.g. cartpole/ppo-expert-v0')
    parser.add_argument(
        "--out", default=None, help="Minari's datasets root (default: MINARI_DATASETS_PATH or ~/.minari/datasets)"
    )
    parser.add_argument(
        "--env-id",
        default=None,
        help="the gymnasium id, when the dataset's env is not env=gym but has exactly its spaces",
    )
    args = parser.parse_args(argv)
    try:
        path = export_minari(args.dataset, args.dataset_id, args.out, args.env_id)
    except UserError as err:
        print(f"export_minari: error: {err}", file=sys.stderr)
        sys.exit(2)
    print(f"minari dataset {args.dataset_id}: {path}")


if __name__ == "__main__":
    main()
