"""The ``dpefe`` console script's entry point, outside the package: a Ctrl-C or SIGTERM that lands while ``dpefe``
is still importing ends with the same one line and exit status (130, 143) as one that lands later (see
``dpefe._src.cli``)."""

from __future__ import annotations

import signal
import sys


def main() -> int:
    """Import the command line and run it; 130 (Ctrl-C) or 143 (SIGTERM) if stopped while importing.

    Both signals (where not ignored) are held until the import ends: raised inside a compiled extension's
    initialisation (numpy's), an interrupt would surface as an ``ImportError``, and SIGTERM's default action would
    end the process without a word. From the end of the import on, SIGTERM raises ``Terminated``, which the
    command unwinds as a Ctrl-C.
    """
    caught: list[int] = []
    wanted = [s for s in (signal.SIGINT, signal.SIGTERM) if signal.getsignal(s) is not signal.SIG_IGN]
    held = {s: signal.signal(s, lambda number, frame: caught.append(number)) for s in wanted}
    try:
        from dpefe._src.cli import main as run
        from dpefe._src.cli import stopped
        from dpefe._src.errors import raise_terminated
    except BaseException:
        for number, handler in held.items():
            signal.signal(number, handler)
        raise
    if signal.SIGINT in held:
        signal.signal(signal.SIGINT, held[signal.SIGINT])
    if signal.SIGTERM in held:  # where it was ignored (``nohup``), it stays ignored
        signal.signal(signal.SIGTERM, raise_terminated)
    if caught:
        return stopped(caught[0], before=True)
    try:
        return run()
    except KeyboardInterrupt as exc:  # landed before the command's own handler took over
        return stopped(exc)
    except BrokenPipeError:  # the reader stopped early (``dpefe run ... | head``): what it read stands
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # and Python's own flush at exit is quiet
        return 141  # 128 + SIGPIPE, as a shell reports a command that a closed pipe stopped


if __name__ == "__main__":
    sys.exit(main())
