"""The frame every console script but `unified-run` (Hydra's) shares: `--help`, a user mistake as one line
`PROG: error: ...` with exit status 2, Ctrl-C as exit status 130."""

from __future__ import annotations

import sys
from typing import Callable, Optional, TypeVar

from unified.common.errors import UserError, one_line_text

T = TypeVar("T")


def console_main(prog: str, help_text: str, argv: Optional[list[str]], body: Callable[[list[str]], T]) -> Optional[T]:
    """What `body(argv)` returns; None after printing `help_text` for -h / --help."""
    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help") for a in argv):
        print(help_text)
        return None
    try:
        return body(argv)
    except UserError as err:
        print(f"{prog}: error: {one_line_text(str(err))}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        sys.exit(130)
