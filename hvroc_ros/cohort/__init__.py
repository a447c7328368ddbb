"""Virtual cohorts and power analysis on Dask: many simulated participants, then group statistics.

:mod:`participant` runs one virtual participant through the study procedure at the core level
(task functions, no I/O); :mod:`cluster` connects to Dask; :mod:`cohort` and :mod:`power`
orchestrate the tasks and write the results through :mod:`hvroc_ros.io`.
"""
