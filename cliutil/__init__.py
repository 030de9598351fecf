"""What every vfc and ground command shares at its edges: the exit-code table and safe output files.

One meaning per exit code (docs/cli.md prints this table):
"""

from __future__ import annotations

EXIT_OK = 0  # done; every verdict passed
EXIT_VERDICT = 1  # the run finished and a mission verdict failed
EXIT_USAGE = 2  # bad option, bad input file or bad output path (one line, before any work)
EXIT_REFUSED = 3  # the vehicle refused (its MAV_RESULT / MAV_MISSION_* code and item)
EXIT_TIMEOUT = 4  # no answer in time
EXIT_LINK = 5  # the connection could not be opened (port in use, no such host, refused)
EXIT_INTERRUPTED = 130  # Ctrl-C (SIGINT), after writing what was recorded

EXIT_CODES = {
    EXIT_OK: "done; every verdict passed",
    EXIT_VERDICT: "the run finished and a mission verdict failed",
    EXIT_USAGE: "bad option, bad input file or bad output path (checked before any work starts)",
    EXIT_REFUSED: "the vehicle refused (its MAV_RESULT / MAV_MISSION_* code is printed)",
    EXIT_TIMEOUT: "no answer in time (with a hint about the URL)",
    EXIT_LINK: "the connection could not be opened (port in use, bad host, refused)",
    EXIT_INTERRUPTED: "interrupted by Ctrl-C, after writing what was recorded",
}
