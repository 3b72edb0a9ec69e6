"""pneuma-gym: simulator, controllers and Gymnasium environments for 3-DoF pneumatic
parallel mechanisms (Huang et al., Actuators 2024, 13, 89).

Main entry points::

    pneuma_gym.simulate(...)     # one closed-loop rollout -> Rollout (metrics, plots, files)
    pneuma_gym.evaluate(...)     # M gain vectors x K plants, compiled and parallel
    pneuma_gym.simulate_open_loop(...)   # valve commands in, time series out

Importing the package is cheap: the public names of :data:`__all__` and the subpackages
(``pneuma_gym.plant``, ``pneuma_gym.envs``, ...) are imported on first attribute access
(PEP 562), and the Gymnasium environments are registered without importing Gymnasium
(:mod:`pneuma_gym.envs.registration`): ``import pneuma_gym`` and ``import
pneuma_gym.plant`` load no Gymnasium. The physics is documented in ``docs/model.md``.

>>> import pneuma_gym
>>> pneuma_gym.__version__
'0.1.0'
>>> pneuma_gym.preset("paper-rig").cylinder.stroke
0.1
"""

from __future__ import annotations

import importlib
import pkgutil

from pneuma_gym.envs.registration import register_when_gymnasium_loads

__version__ = "0.1.0"

#: Public name -> module that defines it (imported on first access).
_PUBLIC = {
    "CooperativeOptions": "pneuma_gym.controllers.config",
    "CostBreakdown": "pneuma_gym.cost",
    "CostWeights": "pneuma_gym.cost",
    "DomainRandomization": "pneuma_gym.randomization",
    "Evaluation": "pneuma_gym.evaluation",
    "GainLayout": "pneuma_gym.controllers.gains",
    "GainSet": "pneuma_gym.controllers.gains",
    "InitialState": "pneuma_gym.plant.state",
    "PIDOptions": "pneuma_gym.controllers.config",
    "PlantParams": "pneuma_gym.params",
    "Rollout": "pneuma_gym.rollout",
    "Solver": "pneuma_gym.plant.integrator",
    "evaluate": "pneuma_gym.evaluation",
    "layout_for": "pneuma_gym.controllers.gains",
    "preset": "pneuma_gym.params",
    "simulate": "pneuma_gym.rollout",
    "simulate_open_loop": "pneuma_gym.plant.openloop",
}

__all__ = sorted(_PUBLIC)


def _submodules() -> set[str]:
    """Names of the package's direct submodules and subpackages (e.g. ``"plant"``)."""
    return {info.name for info in pkgutil.iter_modules(__path__)}


def __getattr__(name: str) -> object:
    """Import a public name or a submodule on first access (PEP 562).

    Parameters
    ----------
    name : str
        A name of :data:`__all__` or of a submodule (``"plant"``, ``"envs"``, ...).

    Returns
    -------
    object
        The object, cached in the module's namespace so later lookups are direct.

    Raises
    ------
    AttributeError
        For any other name.
    """
    if name in _PUBLIC:
        value = getattr(importlib.import_module(_PUBLIC[name]), name)
    elif name in _submodules():
        value = importlib.import_module(f"{__name__}.{name}")
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}; public "
                             f"names: {', '.join(__all__)}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The module's names, the lazily imported public ones and the submodules included."""
    return sorted(set(globals()) | set(__all__) | _submodules())


register_when_gymnasium_loads()
