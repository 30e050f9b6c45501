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


# ---- skip accounting --------------------------------------------------------------------------
# A missing tool or package makes tests skip, which would silently shrink what CI checks.
# scripts/test passes --expect-skips N (the number this stage is meant to skip); any other number
# of skipped tests fails the session and lists what skipped and why.


def pytest_addoption(parser):
    parser.addoption("--expect-skips", type=int, default=None,
                     help="fail the session unless exactly this many tests (or modules) were skipped")


def pytest_sessionfinish(session, exitstatus):
    expected = session.config.getoption("--expect-skips")
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    if expected is None or reporter is None:
        return
    skipped = reporter.stats.get("skipped", [])
    if len(skipped) == expected:
        return
    lines = [f"expected {expected} skipped, got {len(skipped)}:"]
    for report in skipped:
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        lines.append(f"  {report.nodeid}: {reason}")
    reporter.write_line("\n".join(lines), red=True)
    session.exitstatus = pytest.ExitCode.TESTS_FAILED


# ---- seeds ------------------------------------------------------------------------------------
# Randomized reference tests take their seed from the `seed` fixture: FLUXVLA_TEST_SEED when set,
# otherwise a fixed value derived from the test's id (reproducible, and distinct per parameter
# set). A failing test prints the seed and how to replay it.


@pytest.fixture
def seed(request):
    import zlib
    override = os.environ.get("FLUXVLA_TEST_SEED")
    value = int(override) if override else zlib.crc32(request.node.nodeid.encode()) % (2 ** 31)
    request.node.user_properties.append(("seed", value))
    return value


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if report.failed:
        for name, value in item.user_properties:
            if name == "seed":
                report.sections.append(("seed", f"seed {value} (replay: FLUXVLA_TEST_SEED={value})"))
