"""A `vfc run` subprocess for tests: own ports per instance, bounded start-up, clean shutdown."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def pin_sensors(argv: list[str], profile: str = "ideal") -> list[str]:
    """`vfc run` / `vfc fly` arguments with `--sensors ideal` added unless they name a profile: the suite's
    vehicles fly on perfect sensing (arming at once, centimetre verdicts) where the command's own default is
    `default`; tests/test_default_profile.py checks that default."""
    return list(argv) if "--sensors" in argv else [*argv, "--sensors", profile]


class VehicleProcess:
    """`vfc run --instance N --gcs 127.0.0.1:PORT --speed X` (on ideal sensors unless `extra` names a
    profile, see pin_sensors; `sensors=None` leaves the command's default) and the URL a station listens on."""

    def __init__(self, instance: int, speed: float = 1.0, extra: list[str] | None = None,
                 sensors: str | None = "ideal"):
        self.instance = instance
        self.gcs_port = free_udp_port()
        self.url = f"udpin:127.0.0.1:{self.gcs_port}"
        extra = list(extra or [])
        cmd = [sys.executable, "-m", "vfc.cli", "run", "--instance", str(instance), "--speed", str(speed),
               "--gcs", f"127.0.0.1:{self.gcs_port}", *(pin_sensors(extra, sensors) if sensors else extra)]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                     env=dict(os.environ, PYTHONUNBUFFERED="1"))

    def stop(self, timeout: float = 10.0) -> str:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        return self.proc.stdout.read() if self.proc.stdout else ""

    def __enter__(self) -> "VehicleProcess":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def wait_until(predicate, timeout: float, step: float = 0.05) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(step)
    return predicate()
