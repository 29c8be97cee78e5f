"""What the commands print: library chatter is off unless asked for (``train.verbose=true``).

By default warp's per-module "Module ... load on device" lines and its start-up banner are off (warp's
log level WARNING; warnings and errors still print), and rsl-rl's printout of the actor and critic
modules is replaced by one line with their parameter counts.
"""

from __future__ import annotations

import contextlib
import io
import sys
from collections.abc import Iterator


def set_library_verbosity(verbose: bool) -> None:
    """warp's log level: INFO (module loads, banner) when ``verbose``, else WARNING. Takes effect for
    modules loaded afterwards; call it before the simulator is built."""
    import warp as wp

    wp.config.log_level = wp.LOG_INFO if verbose else wp.LOG_WARNING


@contextlib.contextmanager
def quiet_stdout(quiet: bool = True) -> Iterator[io.StringIO]:
    """Swallow what is printed to stdout inside the block when ``quiet`` (stderr still shows); the text is
    in the yielded buffer."""
    buffer = io.StringIO()
    if not quiet:
        yield buffer
        return
    with contextlib.redirect_stdout(buffer):
        yield buffer


def print_stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)
