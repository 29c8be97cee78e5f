import json

import numpy as np
import onnx
import onnxruntime
import pytest
import torch
from export_helpers import make_run

from deltaloco.config import group_options
from deltaloco.deploy import DeployablePolicy, export_onnx, random_inputs
from deltaloco.deploy.parity import actor_reference
from deltaloco.export import FILES, JOINT_ORDER, export_policy, main
from deltaloco.rundir import CheckpointError


@pytest.mark.parametrize(
    "encoder", ["delta", "delta_no_scout", "delta_no_adaptive_patch", "delta_fixed_sampling", "ame", "mlp"]
)
def test_export_round_trip_matches_the_checkpointed_actor(tmp_path, encoder):
    run, actor = make_run(tmp_path, [f"encoder={encoder}"])
    result = export_policy(run, batch_sizes=(1, 5))
    assert result.out_dir == run / "export"
    assert result.parity.passed and set(result.parity.errors) == {"onnxruntime", "torchscript"}
    # Independent check against the in-memory actor that was saved (not the one export loaded back).
    p, m = random_inputs(
        3, rows=26, cols=16, length_x=2.0, length_y=1.2, generator=torch.Generator().manual_seed(9)
    )
    expected = actor_reference(actor, p, m)
    assert float(expected.std()) > 0.1  # non-trivial outputs, so the tolerance means something
    session = onnxruntime.InferenceSession(str(result.onnx), providers=["CPUExecutionProvider"])
    got_onnx = session.run(["actions"], {"proprio": p.numpy(), "elevation_map": m.numpy()})[0]
    got_ts = torch.jit.load(str(result.torchscript))(p, m)
    assert got_onnx.shape == (3, 12)
    assert np.abs(got_onnx - expected.numpy()).max() < 1e-5
    assert float((got_ts - expected).abs().max()) < 1e-5
    # The deployable module itself is the actor's deterministic path.
    assert float((DeployablePolicy.from_actor(actor)(p, m) - expected).abs().max()) < 1e-6


@pytest.mark.parametrize(
    "encoder,option,value",
    [
        ("delta", "sampler", "fused"),
        ("delta_no_adaptive_patch", "sampler", "fused"),
        ("ame", "attention", "fused"),
        ("ame", "attention", "folded"),
    ],
)
def test_a_run_trained_with_fast_paths_exports_through_the_reference(tmp_path, encoder, option, value):
    run, actor = make_run(tmp_path, [f"encoder={encoder}", f"encoder.{option}={value}"])
    assert getattr(actor.encoder, option) == value
    result = export_policy(run, batch_sizes=(1, 5))
    assert result.parity.passed
    assert json.loads(result.sidecar.read_text())["encoder"]["name"] == encoder  # not another option
    p, m = random_inputs(
        3, rows=26, cols=16, length_x=2.0, length_y=1.2, generator=torch.Generator().manual_seed(9)
    )
    expected = actor_reference(actor, p, m)  # the actor itself, on its fast path
    session = onnxruntime.InferenceSession(str(result.onnx), providers=["CPUExecutionProvider"])
    got_onnx = session.run(["actions"], {"proprio": p.numpy(), "elevation_map": m.numpy()})[0]
    assert np.abs(got_onnx - expected.numpy()).max() < 1e-5
    assert float((torch.jit.load(str(result.torchscript))(p, m) - expected).abs().max()) < 1e-5
    if option == "sampler":
        assert "GridSample" in {
            n.op_type for n in onnx.load(str(result.onnx)).graph.node
        }  # the reference's op
    policy = DeployablePolicy.from_actor(actor)
    assert getattr(policy.encoder, option) == "reference" and getattr(actor.encoder, option) == value


def test_every_encoder_option_is_covered():
    covered = {"delta", "delta_no_scout", "delta_no_adaptive_patch", "delta_fixed_sampling", "ame", "mlp"}
    assert set(group_options("encoder")) == covered


def test_sidecar_matches_the_graph_and_the_config(tmp_path):
    run, _ = make_run(tmp_path, ["encoder=delta_no_scout", "map=high"])
    result = export_policy(run, batch_sizes=(2,))
    meta = json.loads(result.sidecar.read_text())
    from omegaconf import OmegaConf

    cfg = OmegaConf.load(run / "config.yaml")
    rows, cols = int(cfg.map.rows), int(cfg.map.cols)
    assert [i["name"] for i in meta["inputs"]] == ["proprio", "elevation_map"]
    assert meta["inputs"][0]["shape"] == ["batch", 48]
    assert meta["inputs"][1]["shape"] == ["batch", rows, cols, 3]
    assert sum(t["size"] for t in meta["inputs"][0]["layout"]) == 48
    assert meta["outputs"] == [{"name": "actions", "shape": ["batch", 12], "dtype": "float32"}]
    assert meta["joint_order"] == list(JOINT_ORDER)
    assert meta["q_nom"] == pytest.approx(list(cfg.robot.q_nom))
    assert meta["action_scale"] == pytest.approx(float(cfg.env.action_scale))
    assert meta["control_rate_hz"] == pytest.approx(100.0)
    assert meta["encoder"]["name"] == "delta_no_scout"
    assert meta["map"]["rows"] == rows and meta["map"]["cols"] == cols
    assert meta["source"]["iteration"] == 7 and meta["source"]["training_commit"] == "abc123"
    assert meta["source"]["checkpoint"].endswith("model_7.pt")
    import hashlib

    ckpt = run / "checkpoints" / "model_7.pt"
    assert meta["source"]["checkpoint_sha256"] == hashlib.sha256(ckpt.read_bytes()).hexdigest()
    # The ONNX graph has exactly the declared inputs/outputs, with a symbolic batch axis.
    graph = onnx.load(str(result.onnx)).graph
    for declared, value in zip(meta["inputs"] + meta["outputs"], list(graph.input) + list(graph.output)):
        dims = value.type.tensor_type.shape.dim
        assert value.name == declared["name"]
        assert dims[0].dim_param and not dims[0].dim_value
        assert [d.dim_value for d in dims[1:]] == declared["shape"][1:]
        assert value.type.tensor_type.elem_type == onnx.TensorProto.FLOAT


def test_refuses_to_overwrite_unless_forced_or_stamped(tmp_path, capsys):
    run, _ = make_run(tmp_path, ["encoder=mlp"])
    assert main([f"run={run}"]) == 0
    printed = capsys.readouterr().out
    assert "onnxruntime" in printed and "torchscript" in printed and "FAIL" not in printed
    before = {f: (run / "export" / f).read_bytes() for f in FILES}
    with pytest.raises(FileExistsError, match="force=true"):
        export_policy(run)
    assert main([f"run={run}"]) == 2 and "stamp=true" in capsys.readouterr().err
    assert main([f"run={run}", "force=true", "stamp=true"]) == 2
    assert "exclude each other" in capsys.readouterr().err
    assert {f: (run / "export" / f).read_bytes() for f in FILES} == before
    stamped = export_policy(run, stamp=True)
    assert stamped.out_dir != run / "export" and all((stamped.out_dir / f).is_file() for f in FILES)
    forced = export_policy(run, force=True)
    assert forced.out_dir == run / "export"
    assert json.loads((run / "export" / "policy.json").read_text())["exported"]


def test_checkpoint_file_source_and_strict_loading(tmp_path):
    run, _ = make_run(tmp_path, ["encoder=mlp"])
    out = tmp_path / "elsewhere"
    result = export_policy(run / "checkpoints" / "model_7.pt", out=out, batch_sizes=(1,))
    assert result.out_dir == out and result.parity.passed
    # A checkpoint of another encoder does not load into this run's actor.
    other, _ = make_run(tmp_path / "o", ["encoder=ame"])
    (run / "checkpoints" / "model_9.pt").write_bytes((other / "checkpoints" / "model_7.pt").read_bytes())
    with pytest.raises(
        CheckpointError, match=r"model_9\.pt does not fit the run's actor \(Error\(s\) in loading"
    ):
        export_policy(run, out=tmp_path / "x")
    assert not (tmp_path / "x").exists()


def test_bad_opset_names_the_valid_range(tmp_path):
    run, actor = make_run(tmp_path, ["encoder=mlp"])
    with pytest.raises(ValueError, match=r"\[16, 20\]"):
        export_onnx(DeployablePolicy.from_actor(actor), tmp_path / "p.onnx", opset=13)
