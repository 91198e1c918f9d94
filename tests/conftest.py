"""Shared fixtures: one GL context for the session, checked for errors around each
test, the command-line runner, and Mitsuba. Plain helpers (paths, the ../shared
skip, small scenes, the TOML writer) are in ``helpers.py``."""

from __future__ import annotations

import pytest

from deltafield.gpu.context import activate, create_context
from helpers import Cli


@pytest.fixture(scope="session")
def gl_context():
    ctx = create_context()
    yield ctx
    ctx.release()


@pytest.fixture
def ctx(gl_context):
    # Current for the test: commands run in-process make and release contexts of their own.
    activate(gl_context)
    assert gl_context.error == "GL_NO_ERROR", "GL error left over before the test"
    yield gl_context
    activate(gl_context)
    assert gl_context.error == "GL_NO_ERROR", "the test left a GL error"


@pytest.fixture
def cli(capsys) -> Cli:
    """``cli("render", scene, "--out", out)``: ``deltafield.cli.main`` in-process,
    returning its code, stdout and stderr (``.err_lines``); ``cli.in_fresh_process(...,
    ENV=value)`` runs it in a child process instead."""
    return Cli(capsys)


@pytest.fixture(scope="module")
def mi():
    """The mitsuba module with the project's variant selected; skips without Mitsuba."""
    from deltafield.reference.render import configure_llvm_library, select_variant

    configure_llvm_library()  # before the first import of drjit, which reads DRJIT_LIBLLVM_PATH
    mitsuba = pytest.importorskip("mitsuba")
    select_variant()
    return mitsuba


# The suites that start a Ray cluster or a headless browser: `pytest -m "not slow"` leaves them out locally;
# the README's `pytest -q` (CI) runs them.
SLOW_FILES = ("test_cluster",)
SLOW_FIXTURES = {"served", "canvas"}  # tests/test_viewer.py's browser page


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name.startswith(SLOW_FILES) or SLOW_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)
