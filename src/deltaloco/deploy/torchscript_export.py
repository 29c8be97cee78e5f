"""TorchScript export of a :class:`~deltaloco.deploy.policy.DeployablePolicy`.

``torch.jit.script`` is tried first (keeps any control flow); encoders with Python that TorchScript cannot
compile are traced instead: every encoder's control flow depends only on its configuration and the map
shape, never on values, and the batch size is traced symbolically (``aten::size``), so the traced module
is exact for any batch. Which method was used is returned and written to ``policy.json``.
"""

from __future__ import annotations

from pathlib import Path

import torch

from deltaloco.deploy.onnx_export import example_inputs
from deltaloco.deploy.policy import DeployablePolicy


def to_torchscript(policy: DeployablePolicy) -> tuple[torch.jit.ScriptModule, str]:
    """``(module, "script" | "trace")`` for ``policy`` (CPU, eval mode)."""
    policy = policy.cpu().eval()
    try:
        return torch.jit.script(policy), "script"
    except Exception:  # noqa: BLE001 - the scripting frontend raises many error types for unsupported Python
        with torch.no_grad():
            traced = torch.jit.trace(policy, example_inputs(policy, batch=2), check_trace=False)
        return traced, "trace"


def export_torchscript(policy: DeployablePolicy, path: str | Path) -> tuple[Path, str]:
    """Save ``policy`` as a TorchScript archive at ``path`` (load with ``torch.jit.load``).

    Returns ``(path, method)`` with ``method`` ``"script"`` or ``"trace"``.
    """
    module, method = to_torchscript(policy)
    path = Path(path)
    torch.jit.save(module, str(path))
    return path, method
