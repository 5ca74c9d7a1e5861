"""Sweeps: any build parameter over a grid or lists, seeds included, into one resumable
results table (CSV and JSON lines), on local processes or a Ray cluster."""

from trussim.sweeps.engine import Engine, run_sweep
from trussim.sweeps.spec import SweepPoint, SweepSpec, from_flags, load_spec
from trussim.sweeps.table import Row, read_rows

__all__ = ["Engine", "Row", "SweepPoint", "SweepSpec", "from_flags", "load_spec",
           "read_rows", "run_sweep"]
