"""`vfc sweep`: many flights from one study spec, on every core or on a Dask cluster.

spec.py parses and expands a TOML study into runs; run.py flies one run (in any
process) and returns its table row; engine.py schedules runs in-process, on an
embedded LocalCluster or on a running cluster; table.py is the journal and the
CSV/Parquet table; summary.py writes summary.md and the figures; cli.py is the
subcommand.
"""
