"""The tables say which terrain layouts a stage-10 SR cell used (held-out, the run's own tiles, old CSVs)."""

from __future__ import annotations

import pandas as pd
import pytest
from analysis_runs import make_run, metrics_frame, training_evals

from deltaloco.analysis import paper
from deltaloco.analysis.runs import load_runs
from deltaloco.analysis.tables import LAYOUTS_RULE, build_sim


def _sim(tmp_path, layouts: str | None):
    evals = training_evals({t: [0.5, 0.7] for t in paper.TRAINING_TERRAINS})
    if layouts is None:  # an evals CSV written before the layouts column
        evals = [{k: v for k, v in r.items() if k != "layouts"} for r in evals]
    else:
        evals = [{**r, "layouts": layouts} for r in evals]
    run = make_run(
        tmp_path / "runs", "delta-s0", encoder="delta", metrics=metrics_frame([0.1, 0.2]), evals=evals
    )
    if layouts is None:
        assert "layouts" not in pd.read_csv(next((run / "evals").glob("*.csv"))).columns
    return build_sim(load_runs(tmp_path / "runs"))


@pytest.mark.parametrize(
    ("layouts", "footnote"),
    [("heldout", None), ("training", "own training tiles"), (None, "written before held-out layouts")],
)
def test_sr_cells_footnote_the_layouts_unless_held_out(tmp_path, layouts, footnote):
    t = _sim(tmp_path, layouts)
    cell = t.cell("DELTA", "gaps")
    assert cell.mean == pytest.approx(60.0)
    texts = [t.footnotes[n - 1] for n in cell.notes]
    if footnote is None:
        assert not any("training tiles" in x for x in texts)
    else:
        assert any(footnote in x for x in texts), texts
    assert any(LAYOUTS_RULE in x for x in t.footnotes)
