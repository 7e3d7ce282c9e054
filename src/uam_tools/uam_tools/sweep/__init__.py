"""`uam sweep`: parameter sweeps and Monte Carlo runs of batch mode.

On a local pool of processes or a Dask cluster (docs/sweeps.md).

spec.py reads and checks a sweep file and expands it into runs; worker.py is what a worker
executes for one run (uam_core only, no ROS); engines.py runs them; results.py keeps the
rows; progress.py shows them; plot.py draws the figures; command.py is the command line.
"""
