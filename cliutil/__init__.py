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


import argparse  # noqa: E402
import re  # noqa: E402

# argparse takes "-inf", "-nan" and "-1e5" for options; on these command lines they are numbers
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


class Parser(argparse.ArgumentParser):
    """An ArgumentParser that reads negative numbers as numbers and whose errors are one line
    ("prog: error: ...", naming the option) with exit code 2; its sub-parsers are Parsers too."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self._negative_number_matcher = NEGATIVE_NUMBER

    def add_subparsers(self, **kw):
        kw.setdefault("parser_class", Parser)
        return super().add_subparsers(**kw)

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")
