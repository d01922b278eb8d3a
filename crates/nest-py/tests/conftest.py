"""Shared fixtures of the nest_rs tests: the repository root, the xtask binary that writes the
Rust side of every comparison, and a runner for it."""

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]


def xtask_binary():
    """`$NEST_XTASK`, else the workspace's release build (`cargo build --release -p xtask`)."""
    env = os.environ.get("NEST_XTASK")
    path = Path(env) if env else ROOT / "target" / "release" / "xtask"
    return path if path.exists() else None


@pytest.fixture(scope="session")
def xtask():
    path = xtask_binary()
    if path is None:
        pytest.skip("no xtask binary: run `cargo build --release -p xtask` (or set NEST_XTASK)")

    def run(*args):
        out = subprocess.run(
            [str(path), *map(str, args)], cwd=ROOT, capture_output=True, text=True
        )
        if out.returncode != 0:
            raise AssertionError(f"xtask {' '.join(map(str, args))} failed:\n{out.stderr}")
        return out.stdout

    return run
