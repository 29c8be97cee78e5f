"""deltaloco.cli: every tool's root config composes, and bad overrides are one line and exit status 2."""

from __future__ import annotations

import pytest

from deltaloco.cli import compose_tool, run_overrides, run_tool
from deltaloco.config import UsageError, load_eval_config

TOOLS = (
    "evaluate",
    "evaluate_figures",
    "export",
    "play",
    "tables",
    "analysis/episodes",
    "analysis/gradients",
    "analysis/compare",
    "analysis/run_summary",
)


@pytest.mark.parametrize("name", TOOLS)
def test_every_root_config_composes(name):
    required = {
        "tables": [],
        "analysis/compare": ["runs=[a]", "out=b"],
        "analysis/run_summary": ["run=a", "out=b"],
    }
    cfg = compose_tool(name, required.get(name, ["run=a"]))  # raises for a required key left unset
    assert "hydra" not in cfg


def test_overrides_of_the_tool_the_protocol_and_the_run():
    cfg = compose_tool(
        "evaluate",
        ["run=runs/x", "suites=[training]", "evaluate.layouts=training", "set.env.episode_length_s=0.5"],
    )
    assert cfg.run == "runs/x" and list(cfg.suites) == ["training"] and cfg.evaluate.layouts == "training"
    assert cfg.evaluate.seeds == [0, 1, 2, 3, 4]  # conf/evaluate/default.yaml through the defaults list
    more = ["set.terrain=fine", "set.env.commands.lin_vel_x=[0.5,0.5]", "+set.seed=3"]
    cfg = compose_tool("play", ["run=r", *more])
    assert run_overrides(cfg.set) == ["terrain=fine", "env.commands.lin_vel_x=[0.5,0.5]", "seed=3"]
    assert load_eval_config(["layouts=training"]).layouts == "training"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        ([], "missing required run=<value>"),
        (["run=x", "bogus=1"], "unknown key 'bogus'; valid keys: device, episodes, evaluate,"),
        (["run=x", "evaluate.suites.attention.nope=1"], "valid keys of evaluate.suites.attention: _target_,"),
        (["run=[x"], "no viable alternative"),
    ],
)
def test_bad_overrides_are_one_line(argv, message):
    with pytest.raises(UsageError, match=message.replace("[", r"\[")) as err:
        compose_tool("evaluate", argv)
    assert "\n" not in str(err.value)


def test_run_tool_reports_usage_errors_and_help(capsys):
    def refuse(cfg):
        raise ValueError(f"format={cfg.format!r} refused")

    assert run_tool("prog", "tables", refuse, ["format=md"]) == 2
    assert capsys.readouterr().err == "prog: error: format='md' refused\n"
    assert run_tool("prog", "tables", refuse, ["formt=md"]) == 2
    assert "unknown key 'formt'; valid keys: figures, format," in capsys.readouterr().err
    assert run_tool("prog", "tables", refuse, ["--help"], doc="the doc") == 0
    out = capsys.readouterr().out
    assert "the doc" in out and "include_unfinished: false" in out
