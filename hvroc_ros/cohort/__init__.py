"""Virtual cohorts and power analysis on Dask: many simulated participants, then group statistics.

:mod:`participant` runs one virtual participant through the study procedure, with recorded
blocks (the study itself, sessions on the in-process transport) or sampled ones (the core's
Monte Carlo, no I/O); :mod:`cluster` connects to Dask; :mod:`cohort` and :mod:`power` orchestrate
the tasks and write the results through :mod:`hvroc_ros.io`.
"""

# How a virtual participant's blocks are made (``hvroc cohort --blocks``). recorded: the study
# procedure, every block a lockstep session of the node graph on the in-process transport;
# sampled: the core's batched Monte Carlo of the same model (no nodes, no bags).
BLOCKS = ('recorded', 'sampled')
