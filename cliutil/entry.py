"""The installed `vfc` and `ground` commands: Ctrl-C while the heavy modules (numpy, numba, pymavlink) are
still importing is one line and exit 130 too, not a traceback; a closed pipe (`| head`) ends quietly."""

from __future__ import annotations

import os
import sys

from . import EXIT_INTERRUPTED
from .ctrlc import HeldCtrlC


def _run(prog: str, module: str, heavy: tuple[str, ...] = ()) -> int:
    # While the libraries import, Ctrl-C only sets a flag: some of them catch everything (bare `except:`),
    # which would swallow a KeyboardInterrupt and go on as if nothing had been pressed.
    with HeldCtrlC() as held:
        main = __import__(module, fromlist=["main"]).main
        for name in heavy:  # what main() would import first, imported here under the flag
            __import__(name)
    if held.pressed:
        print(f"{prog}: interrupted while starting; nothing was done", file=sys.stderr)
        return EXIT_INTERRUPTED
    try:
        return main()
    except BrokenPipeError:  # `vfc fly ... | head`: the reader left; not an error of ours
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # so the interpreter's final flush does not fail again
        return 0


def vfc() -> int:
    return _run("vfc", "vfc.cli", ("vfc.fly", "vfc.run", "vfc.demo", "vfc.openloop"))


def ground() -> int:
    return _run("ground", "ground.cli", ("logs.cli",))


if __name__ == "__main__":
    prog = sys.argv.pop(1) if len(sys.argv) > 1 else ""
    if prog not in ("vfc", "ground"):
        sys.exit("usage: python -m cliutil.entry vfc|ground ARGS...")
    sys.exit(vfc() if prog == "vfc" else ground())
