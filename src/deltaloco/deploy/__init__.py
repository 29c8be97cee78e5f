"""Deployment of a trained actor: the deterministic policy module, ONNX / TorchScript export, parity
checks and CPU latency (``python -m deltaloco.export``; see docs/export.md)."""

from deltaloco.deploy.onnx_export import export_onnx, onnx_session
from deltaloco.deploy.parity import ParityReport, check_parity, random_inputs
from deltaloco.deploy.policy import DeployablePolicy, Policy, build_actor, load_policy
from deltaloco.deploy.torchscript_export import export_torchscript

__all__ = [
    "DeployablePolicy",
    "ParityReport",
    "Policy",
    "build_actor",
    "check_parity",
    "export_onnx",
    "export_torchscript",
    "load_policy",
    "onnx_session",
    "random_inputs",
]
