"""Bundled robot assets (MJCF) shipped inside the package."""

from __future__ import annotations

from pathlib import Path

_ROBOTS = Path(__file__).resolve().parent / "robots"


def robot_asset_names() -> list[str]:
    """Names of the bundled robot assets, e.g. ``["raibo_like"]``."""
    return sorted(p.stem for p in _ROBOTS.glob("*.xml")) + sorted(p.stem for p in _ROBOTS.glob("*.urdf"))


def robot_asset_path(name: str) -> Path:
    """Absolute path of the bundled robot asset ``name`` (``.xml`` MJCF or ``.urdf``).

    Raises:
        ValueError: ``name`` is not a bundled asset; the message lists the valid names.
    """
    for suffix in (".xml", ".urdf"):
        path = _ROBOTS / f"{name}{suffix}"
        if path.is_file():
            return path
    raise ValueError(f"unknown robot asset {name!r}; bundled assets: {robot_asset_names()}")
