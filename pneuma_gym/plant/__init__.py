"""Plant physics of the pneumatic platform: valves, chambers, pistons, sensors, integrator.

No gymnasium here: the plant is a pure function of parameters, state and commands. The
names below are imported on first access (PEP 562), so ``from pneuma_gym.plant import
layout`` loads neither the kernels nor the kernel-cache check. The model is described in
``docs/model.md``.
"""

from __future__ import annotations

import importlib
import sys
import types

#: Public name -> module that defines it (imported on first access).
_PUBLIC = {
    "InitialState": "pneuma_gym.plant.state",
    "PackedPlant": "pneuma_gym.plant.pack",
    "PlantTrajectory": "pneuma_gym.plant.openloop",
    "Solver": "pneuma_gym.plant.integrator",
    "initial_state": "pneuma_gym.plant.state",
    "pack": "pneuma_gym.plant.pack",
    "simulate_open_loop": "pneuma_gym.plant.openloop",
}

__all__ = sorted(_PUBLIC)


def __getattr__(name: str) -> object:
    """Import a public name on first access (PEP 562).

    Parameters
    ----------
    name : str
        A name of :data:`__all__`.

    Returns
    -------
    object
        The object, cached in the module's namespace.

    Raises
    ------
    AttributeError
        For any other name (submodules are found by the import system as usual).
    """
    if name not in _PUBLIC:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}; public "
                             f"names: {', '.join(__all__)}")
    value = getattr(importlib.import_module(_PUBLIC[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The module's names, the lazily imported public ones included."""
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """The package's module type: a public name that is also a submodule stays the name.

    ``pack`` is both the function :func:`pneuma_gym.plant.pack.pack` and the submodule
    ``pneuma_gym.plant.pack``. When the import system loads that submodule it binds it as
    an attribute of the package; this keeps the attribute the function instead (what the
    former eager ``from pneuma_gym.plant.pack import pack`` here did), so
    ``from pneuma_gym.plant import pack`` gives the function whatever was imported first.
    """

    def __setattr__(self, name: str, value: object) -> None:
        """Bind ``value``, or, for the submodule of a public name, that name's object."""
        if (name in _PUBLIC and isinstance(value, types.ModuleType)
                and value.__name__ == _PUBLIC[name]):
            value = getattr(value, name)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
