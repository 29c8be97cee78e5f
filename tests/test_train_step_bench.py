"""``python -m deltaloco.bench train-step``: a tiny CPU run writes sane outputs; bad variants fail first."""

import json
import math

import pytest
import torch

from deltaloco.bench.__main__ import main as bench_main

TINY = ["--device", "cpu", "--maps", "8x6", "--batch", "8", "--envs", "4", "--steps", "4", "--warmup", "0",
        "--repeats", "1", "--update-repeats", "1"]  # fmt: skip


@pytest.fixture
def one_thread():
    # Two threads on a busy 2-core machine spin against each other: a tiny step then takes 100x longer.
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def test_tiny_run_writes_tables_json_and_plot(tmp_path, one_thread):
    bench_main(
        ["train-step", *TINY, "--encoders", "mlp", "--update-encoders", "mlp", "--update-maps", "8x6",
         "--variants", "reference", "lean", "--profile", "--out", str(tmp_path)]
    )  # fmt: skip
    report = json.loads((tmp_path / "train_step.json").read_text())
    meta, rows = report["meta"], report["rows"]
    assert {"card", "commit", "date", "command"} <= set(meta) and "train-step" in meta["command"]
    cells = {(r["part"], r["variant"]): r for r in rows}
    assert set(cells) == {
        (p, v) for p in ("encoder", "minibatch", "update", "profile") for v in ("reference", "lean")
    }
    for part in ("encoder", "minibatch", "update"):
        for variant in ("reference", "lean"):
            r = cells[part, variant]
            assert "error" not in r, r
            assert 0 < r["seconds"] < 60 and math.isfinite(r["seconds"])
    assert cells["encoder", "reference"]["samples_per_s"] == pytest.approx(
        8 / cells["encoder", "reference"]["seconds"]
    )
    assert cells["encoder", "lean"]["same_as"] == "reference"  # the same encoder is timed once
    assert cells["update", "lean"]["epochs"] == 5 and cells["update", "lean"]["mini_batches"] == 4
    ref, lean = cells["profile", "reference"], cells["profile", "lean"]
    assert ref["encoder_calls"] == 2 and lean["encoder_calls"] == 1  # the joint pass
    assert ref["allocations"]["gather"] >= 9 and lean["allocations"]["gather"] == 0  # preallocated batches
    # rsl-rl's three .item() and its adaptive-KL branch per mini-batch; ours: one float() per update
    assert ref["syncs"]["rsl-rl"] >= 4 and lean["syncs"]["rsl-rl"] == ref["syncs"]["rsl-rl"]
    assert lean["syncs"]["deltaloco"] == pytest.approx(1 / 20)
    table = (tmp_path / "train_step.md").read_text()
    assert "## Whole PPO update() [s]" in table and "| mlp | 8x6 |" in table and meta["commit"] in table
    assert (tmp_path / "train_step.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "variant,message",
    [
        ("fused", "encoder.sampler is an option of none of the selected encoders"),
        ("x:train.no_such_key=1", "unknown config key 'train.no_such_key'; valid keys under 'train'"),
        ("turbo", "unknown variant 'turbo'; valid names"),
        ("x:train.compile=fast", "train.compile='fast'; valid: null"),
        ("x:train.runner.algorithm.batch_buffers=maybe", "batch_buffers must be true or false"),
    ],
)
def test_bad_variants_fail_before_measuring(tmp_path, capsys, variant, message):
    with pytest.raises(SystemExit) as exit_info:
        bench_main(["train-step", *TINY, "--encoders", "mlp", "--variants", variant, "--out", str(tmp_path)])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "train_step.json").exists()


def test_encoder_keys_apply_only_where_the_encoder_takes_them():
    from deltaloco.bench.train_step_variants import parse_variant, variant_config
    from deltaloco.obs_layout import MapSpec

    v = parse_variant("narrow:encoder.embed_dim=32@mlp,delta")
    cfg, why = variant_config("mlp", MapSpec(8, 6), "cpu", v)
    assert why == "" and cfg.encoder.embed_dim == 32
    assert variant_config("ame", MapSpec(8, 6), "cpu", v) == (None, "n/a: narrow is for mlp, delta")
    cfg, why = variant_config("ame", MapSpec(8, 6), "cpu", parse_variant("s:encoder.hidden=[8]"))
    assert cfg is None and why == "n/a: AmeEncoder takes no 'hidden'"
    assert parse_variant("fused+graphs").overrides == (
        "encoder.sampler=fused",
        "train.compile=reduce-overhead",
    )
    # "reference" sets every execution option an encoder has to its reference; one it lacks is itself
    ref = parse_variant("reference")
    cfgs = {e: variant_config(e, MapSpec(8, 6), "cpu", ref) for e in ("delta", "ame", "mlp")}
    assert all(why == "" for _, why in cfgs.values())
    assert cfgs["delta"][0].encoder.sampler == "reference" and "attention" not in cfgs["delta"][0].encoder
    assert cfgs["ame"][0].encoder.attention == "reference" and "sampler" not in cfgs["ame"][0].encoder
    lean, _ = variant_config("delta", MapSpec(8, 6), "cpu", parse_variant("lean"))
    assert lean.encoder.sampler == "auto"  # the default is not the reference
    assert variant_config("ame", MapSpec(8, 6), "cpu", parse_variant("f:encoder.sampler=fused")) == (
        None,
        "n/a: AmeEncoder takes no 'sampler'",
    )
    assert parse_variant("folded").overrides == ("encoder.attention=folded",)
    cfg, why = variant_config("ame", MapSpec(8, 6), "cpu", parse_variant("folded"))
    assert why == "" and cfg.encoder.attention == "folded"
    cfg, _ = variant_config("ame", MapSpec(8, 6), "cpu", parse_variant("f:reference,folded"))
    assert cfg.encoder.attention == "folded"  # after the reference's encoder.attention=reference
    assert variant_config("delta", MapSpec(8, 6), "cpu", parse_variant("folded")) == (
        None,
        "n/a: DeltaEncoder takes no 'attention'",
    )
    only = parse_variant("graphs@delta,26x16")
    assert (only.encoders, only.maps) == (("delta",), ("26x16",))
    assert variant_config("delta", MapSpec(41, 25), "cpu", only) == (None, "n/a: graphs is for 26x16")


def test_merge_keeps_earlier_rows_that_this_run_did_not_measure(tmp_path, one_thread):
    first, second = tmp_path / "a", tmp_path / "b"
    common = [*TINY, "--encoders", "mlp", "--variants", "reference", "lean"]
    bench_main(["train-step", *common, "--parts", "encoder", "--out", str(first)])
    bench_main(["train-step", *common, "--parts", "encoder", "minibatch", "--maps", "8x6", "10x6",
                "--merge", str(first / "train_step.json"), "--out", str(second)])  # fmt: skip
    report = json.loads((second / "train_step.json").read_text())
    assert len(report["meta"]["runs"]) == 2
    by_run = {(r["part"], r["map"]): r["run"] for r in report["rows"] if r["variant"] == "reference"}
    # this run re-measured the encoder at 8x6, so the earlier row is dropped, not mixed in
    assert by_run == {
        ("encoder", "8x6"): 0,
        ("minibatch", "8x6"): 0,
        ("encoder", "10x6"): 0,
        ("minibatch", "10x6"): 0,
    }
    third = tmp_path / "c"
    bench_main(["train-step", *common, "--parts", "minibatch", "--merge", str(first / "train_step.json"),
                "--out", str(third)])  # fmt: skip
    report = json.loads((third / "train_step.json").read_text())
    assert {(r["part"], r["run"]) for r in report["rows"]} == {("minibatch", 0), ("encoder", 1)}
    assert "run 1: card:" in (third / "train_step.md").read_text()
    with pytest.raises(SystemExit):
        bench_main(["train-step", *common, "--merge", str(tmp_path / "missing.json"), "--out", str(third)])
    # the tables of several runs' files, measuring nothing (e.g. on the CPU, of GPU runs)
    joined = tmp_path / "d"
    bench_main(["train-step", "--report-only", "--merge", str(third / "train_step.json"),
                str(second / "train_step.json"), "--out", str(joined)])  # fmt: skip
    report = json.loads((joined / "train_step.json").read_text())
    measured = {(r["part"], r["map"]) for r in report["rows"]}
    assert measured == {("minibatch", "8x6"), ("encoder", "8x6"), ("encoder", "10x6"), ("minibatch", "10x6")}
    assert (joined / "train_step.png").is_file()
    assert "## One PPO mini-batch update" in (joined / "train_step.md").read_text()


def test_merge_renames_a_label_that_an_earlier_run_defined_otherwise():
    from deltaloco.bench.train_step_report import merge_rows, render_markdown

    def run(commit, overrides, seconds):
        meta = {"card": "X", "device": "cuda", "commit": commit, "date": "d", "command": f"c {commit}"}
        meta |= {"batch": 24_576, "envs": 4096, "steps": 24}
        meta["variants"] = {"tf32": {"overrides": overrides, "encoders": ["ame"], "maps": None}}
        row = {"part": "minibatch", "encoder": "ame", "map": "26x16", "variant": "tf32", "seconds": seconds}
        return {"meta": meta, "rows": [row]}

    new, old = (
        run("b", ["encoder.attention=folded", "train.matmul_precision=high"], 0.1),
        run("a", ["x=1"], 0.2),
    )
    new["rows"][0]["part"] = "encoder"
    rows, meta = merge_rows([old], new["rows"], new["meta"])
    assert {(r["part"], r["variant"], r["run"]) for r in rows} == {
        ("encoder", "tf32", 0),
        ("minibatch", "tf32-run1", 1),
    }
    assert meta["variants"]["tf32"]["overrides"][0] == "encoder.attention=folded"
    assert meta["variants"]["tf32-run1"]["overrides"] == ["x=1"]
    assert "| tf32-run1 | `x=1` (only ame) |" in render_markdown(rows, meta)
    # the same definition keeps its label
    rows, meta = merge_rows(
        [run("a", new["meta"]["variants"]["tf32"]["overrides"], 0.2)], new["rows"], new["meta"]
    )
    assert {r["variant"] for r in rows} == {"tf32"} and list(meta["variants"]) == ["tf32"]


def test_the_iteration_part_says_when_torch_compile_compiled_while_timed(tmp_path, one_thread):
    small = "terrain.grid.stages=[1],terrain.resolution=0.05"  # (a variant's overrides split at commas)
    bench_main(
        ["train-step", *TINY, "--encoders", "mlp", "--update-encoders", "mlp", "--update-maps", "8x6",
         "--parts", "iteration", "--iterations", "1", "--warmup-iterations", "0", "--compile-backend",
         "aot_eager", "--variants", f"eager:{small}", f"jit:{small},train.compile=default",
         "--out", str(tmp_path)]
    )  # fmt: skip
    rows = {r["variant"]: r for r in json.loads((tmp_path / "train_step.json").read_text())["rows"]}
    assert "error" not in rows["eager"] and "error" not in rows["jit"], rows
    assert rows["eager"]["collect_s"] > 0 and "note" not in rows["eager"]
    # no warm-up iteration: the first compilation happens while timed, and the table says so
    assert "graph(s) during the timed iterations" in rows["jit"]["note"]
    table = (tmp_path / "train_step.md").read_text()
    assert "jit, mlp 8x6: torch.compile made" in table
