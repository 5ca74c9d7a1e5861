"""The machine a run was made on, for run.json: floating point differs between CPUs and BLAS
kernels, so a result is only comparable bit for bit with one made on the same machine."""

from __future__ import annotations

import os
import platform
from pathlib import Path


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def blas_info() -> list[dict]:
    """Each BLAS library numpy and scipy use, with the kernel (core type) it runs."""
    import numpy  # noqa: F401  (loads the BLAS libraries that the runs use)
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_info

    return [{"library": i.get("internal_api"), "version": i.get("version"),
             "core_type": i.get("architecture"), "threads": i.get("num_threads")}
            for i in threadpool_info() if i.get("user_api") == "blas"]


def machine() -> dict:
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "arch": platform.machine(),
            "system": platform.system(), "blas": blas_info(),
            "openblas_coretype_env": os.environ.get("OPENBLAS_CORETYPE")}


def machine_line() -> str:
    """The machine in one line, as the docs scripts print it beside their figures."""
    m = machine()
    blas = ", ".join(b["core_type"] or "?" for b in m["blas"])
    return f"machine: {m['cpu']}, {m['cores']} cores, BLAS {blas}"
