"""Test-wide settings that must precede any import of mujoco."""

import os

# rendering tests need EGL, and MuJoCo reads MUJOCO_GL once, when it is first imported
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def pytest_collection_finish(session):
    """Start the whole-bridge builds now if a selected test needs them (see physics_case)."""
    if any("bridge_builds" in getattr(item, "fixturenames", ()) for item in session.items):
        import tempfile
        from pathlib import Path

        from physics_case import BRIDGE, BridgeBuilds

        session.config.stash[BRIDGE] = BridgeBuilds(Path(tempfile.mkdtemp(prefix="bridge-")))


def pytest_sessionfinish(session):
    from physics_case import BRIDGE

    builds = session.config.stash.get(BRIDGE, None)
    if builds is not None:
        import shutil

        builds.stop()
        shutil.rmtree(builds.root, ignore_errors=True)
