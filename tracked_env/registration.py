"""Registers ``TrackedVehicle-v0`` with Gymnasium without importing Gymnasium.

Why: ``import tracked_env`` must register the env (``gymnasium.make("TrackedVehicle-v0")`` after it), yet
the leaf packages that import ``tracked_env.params`` (``terrains``, and so ``tracked_env/__init__``) must
not load Gymnasium; and Gymnasium 1.x has no plugin entry points to register through.  So
``register_when_gymnasium_loads()`` registers at once if Gymnasium is already imported, and otherwise puts
a one-shot finder at the front of ``sys.meta_path`` that, when ``gymnasium`` is first imported, wraps its
loader so the env is registered right after ``gymnasium/__init__`` has run; the finder removes itself then.
"""
from __future__ import annotations

import importlib.abc
import importlib.util
import sys

ENV_ID = "TrackedVehicle-v0"


def register() -> None:
    """Register the env with the (imported) Gymnasium, once."""
    gym = sys.modules["gymnasium"]
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="tracked_env.env:TrackedVehicleEnv",
                     vector_entry_point="tracked_env.vector:TrackedVectorEnv")


class _RegisteringLoader(importlib.abc.Loader):
    """Gymnasium's own loader, then ``register()``."""

    def __init__(self, loader):
        self._loader = loader

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module) -> None:
        self._loader.exec_module(module)
        register()

    def __getattr__(self, name: str):                  # get_resource_reader, get_source, is_package, ...
        return getattr(self._loader, name)


class _GymnasiumFinder(importlib.abc.MetaPathFinder):
    """Finds nothing itself: hands out Gymnasium's spec with its loader wrapped, once."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname != "gymnasium":
            return None
        _remove()
        spec = importlib.util.find_spec("gymnasium")    # the remaining finders (this one is gone)
        if spec is not None and spec.loader is not None:
            spec.loader = _RegisteringLoader(spec.loader)
        return spec


_FINDER = _GymnasiumFinder()


def _remove() -> None:
    if _FINDER in sys.meta_path:
        sys.meta_path.remove(_FINDER)


def register_when_gymnasium_loads() -> None:
    """Register now if Gymnasium is imported, else as soon as it is."""
    if "gymnasium" in sys.modules:
        register()
    elif _FINDER not in sys.meta_path:
        sys.meta_path.insert(0, _FINDER)
