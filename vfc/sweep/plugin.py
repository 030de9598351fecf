"""The Dask worker plugin of the sweep engine (a module of its own: `--workers 1` never imports Dask)."""

from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin


class WarmUp(WorkerPlugin):
    """Load vfc and the compiled plant when a worker starts (a replacement worker too), not per run."""

    name = "vfc-warm-up"
    idempotent = True

    def setup(self, worker) -> None:
        from vfc.sweep.run import warm_up

        warm_up()
