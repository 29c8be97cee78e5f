"""Run loading, aggregation, the paper's tables and the learning-curve figures.

Entry point: ``python -m deltaloco.tables``; schema of the run directories read: docs/tables.md.
"""

from deltaloco.analysis.runs import Run, RunSet, encoder_label, load_runs
from deltaloco.analysis.tables import build_all

__all__ = ["Run", "RunSet", "build_all", "encoder_label", "load_runs"]
