"""trussim: decentralized multi-robot truss construction (Yun & Rus) in a kinematic world
and in MuJoCo.

    import trussim
    summary = trussim.build("a-bridge", assemblers=10, deliverers=10, seed=3)
"""

__version__ = "0.1.0"

from trussim.api import build, partition  # noqa: E402

__all__ = ["__version__", "build", "partition"]
