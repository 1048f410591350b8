"""Sweeps: expand a YAML spec into training/evaluation tasks, run them on a local process pool or
on Ray, append one result row per finished task (resumable), and report figures and tables.

Ray is imported only by :class:`dcplan.sweep.executors.RayExecutor`.
"""

from .runner import run_sweep
from .spec import SweepSpec, Task, load_spec

__all__ = ["SweepSpec", "Task", "load_spec", "run_sweep"]
