"""Shared fixtures for the Python reference tests.

The engine is located through FLUXVLA_BUILD_DIR (set by scripts/test); tests that need a binary
that is not built skip with the reason instead of failing obscurely.
"""
import os
import pathlib
import subprocess

import pytest

SOURCE_DIR = pathlib.Path(os.environ.get("FLUXVLA_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))
BUILD_DIR = pathlib.Path(os.environ.get("FLUXVLA_BUILD_DIR", SOURCE_DIR / "build"))


@pytest.fixture(scope="session")
def fluxvla_bin():
    path = BUILD_DIR / "apps" / "fluxvla" / "fluxvla"
    if not path.exists():
        pytest.skip(f"fluxvla binary not built at {path}")
    return path


@pytest.fixture
def run_fluxvla(fluxvla_bin):
    def run(*args, check=True):
        proc = subprocess.run([str(fluxvla_bin), *map(str, args)], capture_output=True, text=True)
        if check and proc.returncode != 0:
            raise AssertionError(f"fluxvla {' '.join(map(str, args))} failed ({proc.returncode}):\n{proc.stderr}")
        return proc
    return run
