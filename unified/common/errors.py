"""The one exception type that means "the user asked for something we cannot do".

The CLI turns it into a single line on stderr and exit status 2; everything else is a bug and
keeps its traceback. Messages quote values through `short` / `one_line`, so that one stays one line.
"""

SHOWN_CHARS = 60  # a value quoted in a message is cut to this many characters (a path, a list, an env variable)


def one_line_text(text: str) -> str:
    """`text` with every character that is not printable (a line break, a tab, U+2028, ...) written as its escape."""
    return text if text.isprintable() else "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def short(value, limit: int = SHOWN_CHARS) -> str:
    """`value` as a message quotes it: line breaks and other unprintable characters escaped (a message is one
    line), cut to `limit` characters."""
    text = one_line_text(str(value))
    return text if len(text) <= limit else text[: limit - 3] + "..."


def one_line(text: str, limit: int = 200) -> str:
    """`text` squeezed onto one line (error messages quote file contents and parser reports)."""
    line = " ".join(str(text).split())
    return line if len(line) <= limit else line[: limit - 3] + "..."


class UserError(Exception):
    """A mistake in the user's input: the message names the problem and the fix."""

    exit_code = 2  # what `unified-run` exits with


class DiskFullError(UserError):
    """A write into the run folder found the disk (or the user's quota) full: the run stops with its
    last complete checkpoint intact; free space, then continue it with resume=true."""


class NonFiniteError(UserError):
    """A loss or a parameter became nan or inf during training: the run stops before any checkpoint of
    the bad state is written; the CLI exits 3, apart from the input mistakes' 2."""

    exit_code = 3


class Interrupted(Exception):
    """SIGINT / SIGTERM stopped a training run after writing a checkpoint; the CLI exits 128 + signal."""

    def __init__(self, signum: int, run_dir, frames: int, how: str | None = None):
        """how: what the user can do next (default: resume the run)."""
        import signal

        self.signum, self.run_dir, self.frames = signum, run_dir, frames
        how = how or f"continue with `unified-run resume=true hydra.run.dir={run_dir}`"
        super().__init__(f"{signal.Signals(signum).name} at frame {frames}: checkpoint written; {how}")
