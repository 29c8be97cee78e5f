"""Every command-line tool answers a run directory that does not exist the same way: one line
``python -m <module>: error: <message naming the path>`` on stderr and exit status 2, no traceback."""

from __future__ import annotations

import importlib

import pytest

TOOLS = {
    "deltaloco.evaluate": lambda missing: [missing],
    "deltaloco.export": lambda missing: [missing],
    "deltaloco.play": lambda missing: [missing],
    "deltaloco.tables": lambda missing: ["--runs", missing],
    "deltaloco.analysis.episodes": lambda missing: [missing],
    "deltaloco.analysis.gradients": lambda missing: [missing],
    "deltaloco.analysis.compare": lambda missing: [missing, "--out", missing + "-compare"],
    "deltaloco.analysis.run_summary": lambda missing: [missing, "--out", missing + "-published"],
}


def _status(main, argv: list[str]) -> int | None:
    try:
        return main(argv)
    except SystemExit as stop:
        return stop.code


@pytest.mark.parametrize("module", sorted(TOOLS))
def test_missing_run_is_a_usage_error(module, tmp_path, capsys):
    missing = str(tmp_path / "no-such-run")
    status = _status(importlib.import_module(module).main, TOOLS[module](missing))
    err = capsys.readouterr().err
    assert status == 2, err
    assert f"python -m {module}: error: " in err and missing in err
    assert "Traceback" not in err
    assert not any(tmp_path.iterdir())  # nothing written
