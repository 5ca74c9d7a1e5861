"""Packaging: the wheel holds the `trussim` namespace only, and works installed on its own.

How the installed wheel is checked (the approach, and why):

* The wheel is built from a copy of the source tree in tmp: an in-tree setuptools build would
  write `build/` and `*.egg-info` into the working tree, and a stale `build/lib` from an earlier
  build can smuggle deleted modules into the wheel and hide a packaging bug.
* A plain venv (no `--system-site-packages`, no pip of its own) gets the wheel with
  `pip --python NEWVENV/bin/python install --no-deps --no-index`: nothing else lands in it.
* Before its third-party dependencies are reachable, the new venv must find `trussim` in its own
  site-packages and must NOT find numpy: so what it imports is the wheel, not this checkout.
* Then the dependencies (numpy, scipy, mujoco, ...) are borrowed from the dev venv through a
  `.pth` file in the new venv. Lines of a `.pth` file are *appended* to sys.path, after the
  venv's own site-packages, so the wheel's `trussim` always wins over anything in the dev venv;
  and the dev venv's own `.pth` files (its editable-install finder that maps `trussim.*` onto
  this checkout) are not run, because only site directories have their `.pth` files processed.
  PYTHONPATH would instead go *before* site-packages and could shadow the wheel.
* Everything runs with cwd in tmp and PYTHONPATH unset, so the checkout's top-level folders
  (`models/`, `envs/`, ...) are not importable by accident.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
BUILTINS = ("a-bridge", "a-bridge-3d", "m-bridge", "m-bridge-3d")
MUST_HAVE = (
    "trussim/__init__.py",
    "trussim/cli.py",
    "trussim/models/truss.py",
    "trussim/envs/kinematic.py",
    "trussim/controllers/coverage.py",
    "trussim/render/structure_plot.py",
    "trussim/assets/structures/a-bridge.toml",
    "trussim/assets/robots/assembler/assembler.xml",
    *(f"trussim/assets/structures/{name}.toml" for name in BUILTINS),
)
NOT_TOP_LEVEL = ("models", "envs", "controllers", "render", "assets", "tests")
IGNORE = shutil.ignore_patterns(".venv", ".git", "build", "dist", "*.egg-info", "runs", "out",
                                "__pycache__", ".pytest_cache", ".ruff_cache")


def run(cmd: list, *, cwd: Path, env: dict | None = None, timeout: int = 300) -> str:
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)
    assert proc.returncode == 0, f"{cmd} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def clean_env() -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["OPENBLAS_NUM_THREADS"] = "1"
    env["PYTHONNOUSERSITE"] = "1"
    return env


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    shutil.copytree(REPO, src, ignore=IGNORE)
    dist = tmp / "dist"
    run([sys.executable, "-m", "pip", "wheel", src, "--no-deps", "--quiet", "-w", dist],
        cwd=tmp, env=clean_env())
    wheels = list(dist.glob("trussim-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


def test_wheel_file_list(wheel):
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        dist_info = next(n.split("/")[0] for n in names if n.endswith(".dist-info/METADATA"))
        top_level = z.read(f"{dist_info}/top_level.txt").decode().split()
        entry_points = z.read(f"{dist_info}/entry_points.txt").decode()
    for name in MUST_HAVE:
        assert name in names, f"{name} missing from the wheel"
    tops = {n.split("/")[0] for n in names}
    assert tops == {"trussim", dist_info}, f"unexpected top-level entries: {sorted(tops)}"
    for folder in NOT_TOP_LEVEL:
        assert not [n for n in names if n.split("/")[0] == folder], folder
    assert top_level == ["trussim"]
    assert "trussim = trussim.cli:main" in entry_points
    assert not [n for n in names if "__pycache__" in n or n.endswith(".pyc")]


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("venv")
    venv = root / "venv"
    run([sys.executable, "-m", "venv", "--without-pip", venv], cwd=root)
    python = venv / "bin" / "python"
    run([sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", "--no-index",
         "--quiet", wheel], cwd=root, env=clean_env())
    return venv


def probe(python: Path, cwd: Path, code: str) -> dict:
    return json.loads(run([python, "-c", code], cwd=cwd, env=clean_env()))


def test_installed_wheel_runs_on_its_own(venv, tmp_path):
    python = venv / "bin" / "python"
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    site = Path(probe(python, elsewhere, "import json, sysconfig; "
                                         "print(json.dumps(sysconfig.get_path('purelib')))"))
    assert site.resolve().is_relative_to(venv.resolve())

    # 1. Before the dependencies are reachable: trussim is the wheel's, numpy is nowhere.
    found = probe(python, elsewhere, "import importlib.util as u, json; print(json.dumps("
                                     "{m: getattr(u.find_spec(m), 'origin', None) "
                                     "for m in ('trussim', 'numpy', 'models', 'envs')}))")
    assert found["numpy"] is None, "the new venv is not isolated from the dev venv"
    assert found["models"] is None and found["envs"] is None, "repo folders are importable"
    assert Path(found["trussim"]).resolve().is_relative_to(site.resolve())

    # 2. Borrow the third-party dependencies (appended to sys.path: see the module docstring).
    (site / "_dev_venv_deps.pth").write_text(sysconfig.get_path("purelib") + "\n")
    where = probe(python, elsewhere, "import json, numpy, trussim, trussim.cli, "
                                     "trussim.models.truss as t, trussim.envs.kinematic as k; "
                                     "from importlib import resources as r; "
                                     "a = r.files('trussim.assets') / 'robots/assembler'; "
                                     "print(json.dumps({'trussim': trussim.__file__, "
                                     "'truss': t.__file__, 'kinematic': k.__file__, "
                                     "'cli': trussim.cli.__file__, 'numpy': numpy.__file__, "
                                     "'xml': (a / 'assembler.xml').is_file(), "
                                     "'builtins': t.builtin_names()}))")
    for module in ("trussim", "truss", "kinematic", "cli"):
        assert Path(where[module]).resolve().is_relative_to(venv.resolve()), where
        assert not Path(where[module]).resolve().is_relative_to(REPO), where
    assert not Path(where["numpy"]).resolve().is_relative_to(venv.resolve())
    assert where["xml"] is True
    assert set(where["builtins"]) >= set(BUILTINS)

    # 3. The console script of the new venv, from a folder outside the checkout.
    script = venv / "bin" / "trussim"
    assert str(venv) in "\n".join(script.read_text().splitlines()[:3]), "script not bound to venv"
    out = run([script, "structures"], cwd=elsewhere, env=clean_env())
    listed = {line.split()[0] for line in out.splitlines() if line.strip()}
    assert listed == set(where["builtins"]) >= set(BUILTINS)
    assert "a-bridge" in out and "50 nodes" in out
    assert list(elsewhere.iterdir()) == []
