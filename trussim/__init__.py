"""trussim: decentralized multi-robot truss construction (Yun & Rus) in a kinematic world
and in MuJoCo.

    import trussim
    summary = trussim.build("a-bridge", assemblers=10, deliverers=10, seed=3)
"""

__version__ = "0.1.0"
__all__ = ["__version__", "build", "partition"]


def __getattr__(name: str):
    # lazy, so that importing one subpackage (the controllers, say) loads nothing else
    if name in ("build", "partition"):
        from trussim import api

        return getattr(api, name)
    raise AttributeError(f"module 'trussim' has no attribute {name!r}")
