"""The rich consoles the command lines print with."""

from __future__ import annotations

import sys

from rich.console import Console

# Wide enough for any summary table: rich would otherwise cut every line to 80 columns (or
# $COLUMNS) when the output is a file or a pipe, truncating clip and run names.
PIPE_WIDTH = 1000


def output_console(*, stderr: bool = False) -> Console:
    """A console at the terminal's width, or unwrapped (``PIPE_WIDTH``) when not a terminal."""
    stream = sys.stderr if stderr else sys.stdout
    width = None if stream.isatty() else PIPE_WIDTH
    return Console(stderr=stderr, width=width)
