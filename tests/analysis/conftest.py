"""Fixtures of tests/analysis: a tmp runs root of constructed run directories (see analysis_runs.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
from analysis_runs import build_runs_root


@pytest.fixture
def runs_root(tmp_path: Path) -> Path:
    """DELTA 26x16 standard x2 seeds (full evals), AME 26x16 standard x1 (metrics only), nothing else."""
    return build_runs_root(tmp_path / "runs")
