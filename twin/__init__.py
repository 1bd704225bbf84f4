"""trailer-twin: the MuJoCo digital twin of an Ackermann vehicle towing a trailer."""

import os as _os

# The twin never renders. With MUJOCO_GL unset, `import mujoco` loads GLFW, whose library search
# starts one `python -c` probe per candidate library; a process stopped by a signal during that
# import leaves the probes to die with EOFError/BrokenPipeError tracebacks on the terminal. Every
# project module imports mujoco after this package, so "disable" here keeps them (and the workers
# they start, which inherit it) headless. A user's own MUJOCO_GL (to render: glfw, egl) is kept.
_os.environ.setdefault("MUJOCO_GL", "disable")

# every trailer folder of the assets and of $TRAILER_TWIN_TRAILERS (twin.trailers): no hand-kept list;
# twin.registry.TRAILERS maps the same names to their default configs and builds twins from them
from twin.trailers import FILES as _TRAILER_FILES  # noqa: E402

TRAILERS: tuple[str, ...] = tuple(_TRAILER_FILES)
TERRAINS: tuple[str, ...] = ("flat", "bumpy")

__all__ = ["TRAILERS", "TERRAINS", "Twin", "TwinConfig", "TwinConfigError", "load", "system_params"]

_LAZY = {
    "Twin": "twin.sim",
    "TwinConfig": "twin.config",
    "TwinConfigError": "twin.errors",
    "system_params": "twin.params",
}


def __getattr__(name: str):  # lazy, so `from twin import TRAILERS` stays import-light
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'twin' has no attribute {name!r}")


def load(trailer: str, **overrides):
    """A :class:`twin.sim.Twin` towing ``trailer``: its default config with ``overrides``
    (``twin.registry.TRAILERS.load``)."""
    import importlib  # lazy: the registry imports the config records, the Twin MuJoCo

    return importlib.import_module("twin.registry").TRAILERS.load(trailer, **overrides)
