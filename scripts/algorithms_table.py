"""Writes docs/algorithms.md: the thesis's Table 3 regenerated from the algorithms' and networks' declarations.

.venv/bin/python scripts/algorithms_table.py          # rewrite docs/algorithms.md
.venv/bin/python scripts/algorithms_table.py --check  # exit 1 if the file is out of date
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from unified.algorithms.base import support_table  # noqa: E402

DOC = ROOT / "docs" / "algorithms.md"
HEADER = """# Algorithms

What each algorithm supports (the thesis's Table 3), generated from the code's own declarations
(`supports_discrete`, `supports_continuous`, `accepts_recurrent`, `accepts_image_input`,
`on_policy`, `needs_demonstrations`) and each registered network's capabilities (`recurrent`,
`image_input`), one column per network, by `scripts/algorithms_table.py`;
`tests/algorithms/test_algorithms_table.py` fails when this file and the code disagree. Asking for a pairing
marked `-` is a user mistake: `unified-run` says so in one line.

"""


def render() -> str:
    return HEADER + support_table()


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare instead of writing")
    args = parser.parse_args(argv)
    if args.check:
        if not DOC.is_file() or DOC.read_text() != render():
            print(f"{DOC} is out of date: run .venv/bin/python scripts/algorithms_table.py", file=sys.stderr)
            sys.exit(1)
        return
    DOC.write_text(render())
    print(f"wrote {DOC}")


if __name__ == "__main__":
    main()
