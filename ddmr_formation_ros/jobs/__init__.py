"""The jobs: each runs something end to end on the package's libraries (the core, settings,
messages, bag, launcher) and is what a subcommand calls.

simulate (the offline run), plot (the figures of a bag), reproduce (the paper's table through
the graph) and reproduce_report (its REPORT.md), tuning (the gain study), sweep (Monte Carlo and
parameter sweeps on Dask) and sweep_bench, bench and capacity (the benchmarks).
"""
