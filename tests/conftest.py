"""Shared fixtures: small synthetic datasets made through the public API."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from dpl_data.dataset import Dataset  # noqa: E402
from dpl_data.synthetic import make_synthetic_dataset  # noqa: E402


@pytest.fixture
def synthetic_dataset(tmp_path: Path) -> Dataset:
    """Three 30-frame stereo episodes at positions A, C, E."""
    return make_synthetic_dataset(tmp_path / "ds", episodes=3, frames=30)


def tree_hashes(root: Path) -> dict[str, str]:
    """SHA-256 of every file below `root` (or of `root` itself), to prove nothing changed."""
    root = Path(root)
    files = [root] if root.is_file() else sorted(p for p in root.rglob("*") if p.is_file())
    return {str(p): hashlib.sha256(p.read_bytes()).hexdigest() for p in files}


@pytest.fixture(scope="module")
def stack():
    """One stack scene per test module (building and rendering a scene costs; tests reset it)."""
    from teleop.scenes import make_scene

    scene = make_scene("stack")
    yield scene
    scene.close()


@pytest.fixture(scope="module")
def handover():
    """One handover scene per test module."""
    from teleop.scenes import make_scene

    scene = make_scene("handover")
    yield scene
    scene.close()
