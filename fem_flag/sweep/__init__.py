"""Parameter sweeps: a sweep file's points run as Dask tasks into content-addressed, resumable
directories, with tables and a plot (``fem-flag sweep``; README, Sweeps).

:mod:`~fem_flag.sweep.spec` reads and validates sweep files, :mod:`~fem_flag.sweep.execute`
runs the points on a Dask cluster, :mod:`~fem_flag.sweep.report` writes the tables and the plot
from the point directories.
"""

from .execute import ClusterPlan, plan_cluster, point_state, run_point, run_sweep
from .report import collect_rows, combine_repeats, write_report
from .spec import Point, Sweep, SweepError, load_sweep, mesh_key, sweep_from_dict

__all__ = ["ClusterPlan", "Point", "Sweep", "SweepError", "collect_rows", "combine_repeats", "load_sweep",
           "mesh_key", "plan_cluster", "point_state", "run_point", "run_sweep", "sweep_from_dict", "write_report"]
