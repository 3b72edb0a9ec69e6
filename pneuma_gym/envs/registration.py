"""Register the PneumaGym environments with Gymnasium without importing Gymnasium.

``import pneuma_gym`` must make ``gym.make("PneumaGym/GainTuning-v0")`` work, whether
Gymnasium is imported before or after it, yet must not import Gymnasium itself (the
physics does not need it). :func:`register_when_gymnasium_loads` therefore

* registers at once if ``gymnasium`` is already in :data:`sys.modules`;
* otherwise puts a one-shot finder at the front of :data:`sys.meta_path`. When
  ``gymnasium`` is imported, the finder asks the other finders for its spec, wraps the
  spec's loader so that the environments are registered right after Gymnasium's
  ``__init__`` has executed, and removes itself. The wrapper hands the module back its
  original loader (``module.__loader__``, ``module.__spec__.loader``), so nothing of it
  remains after the import. This is the post-import-hook pattern of ``wrapt.importer``
  (PEP 369 style), reduced to one module and one hook.

``gym.make("pneuma_gym:PneumaGym/...")`` imports ``pneuma_gym`` after Gymnasium and takes
the first branch. The choice and the alternatives are recorded in ``docs/decisions.md``
("Lazy package and Gymnasium registration").
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Sequence
from importlib.abc import Loader, MetaPathFinder
from importlib.machinery import ModuleSpec
from types import ModuleType

GYMNASIUM = "gymnasium"

#: The environment ids, in the order of the README table.
ENV_IDS = (
    "PneumaGym/GainTuning-v0",
    "PneumaGym/GainScheduling-v0",
    "PneumaGym/ValveControl-v0",
)
#: Entry points as import strings: registering imports none of the environment modules.
ENTRY_POINTS = {
    "PneumaGym/GainTuning-v0": "pneuma_gym.envs.gain_tuning:GainTuningEnv",
    "PneumaGym/GainScheduling-v0": "pneuma_gym.envs.gain_scheduling:GainSchedulingEnv",
    "PneumaGym/ValveControl-v0": "pneuma_gym.envs.valve_control:ValveControlEnv",
}
VECTOR_ENTRY_POINTS = {
    "PneumaGym/GainTuning-v0": "pneuma_gym.envs.vector:GainTuningVectorEnv",
    "PneumaGym/GainScheduling-v0": "pneuma_gym.envs.vector:GainSchedulingVectorEnv",
    "PneumaGym/ValveControl-v0": "pneuma_gym.envs.vector:ValveControlVectorEnv",
}
_lock = threading.RLock()


def register_envs(gym_module: ModuleType | None = None) -> None:
    """Register the PneumaGym environments with Gymnasium (idempotent).

    Parameters
    ----------
    gym_module : module, optional
        The Gymnasium package to register with; imported if not given (the hook passes
        the module whose ``__init__`` it has just executed).
    """
    if gym_module is None:
        import gymnasium as gym_module  # the one Gymnasium import outside pneuma_gym/envs
    for env_id, entry in ENTRY_POINTS.items():
        if env_id in gym_module.registry:
            continue
        gym_module.register(id=env_id, entry_point=entry,
                            vector_entry_point=VECTOR_ENTRY_POINTS[env_id],
                            disable_env_checker=False)


class _RegisteringLoader(Loader):
    """Loader wrapper that runs the real loader, then registers the environments.

    Parameters
    ----------
    loader : importlib.abc.Loader
        Gymnasium's own loader (a ``SourceFileLoader`` for an ordinary install).
    finder : _GymnasiumImportHook
        The hook to remove from :data:`sys.meta_path` once Gymnasium has loaded.
    """

    def __init__(self, loader: Loader, finder: _GymnasiumImportHook) -> None:
        self.loader = loader
        self.finder = finder

    def create_module(self, spec: ModuleSpec) -> ModuleType | None:
        """Delegate module creation to the real loader."""
        return self.loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        """Execute Gymnasium's ``__init__``, restore its loader, then register.

        Raises
        ------
        Exception
            Whatever Gymnasium's own import raises; the hook then stays installed, so a
            later successful import still registers.
        """
        if getattr(module, "__loader__", None) is self:
            module.__loader__ = self.loader
        spec = getattr(module, "__spec__", None)
        if spec is not None and spec.loader is self:
            spec.loader = self.loader
        self.loader.exec_module(module)
        self.finder.remove()
        register_envs(module)

    def __getattr__(self, name: str) -> object:
        """Anything else (``get_code``, ``get_resource_reader``, ...) is the real loader's."""
        return getattr(self.loader, name)


class _GymnasiumImportHook(MetaPathFinder):
    """One-shot :data:`sys.meta_path` finder that wraps Gymnasium's loader (see module)."""

    def find_spec(self, fullname: str, path: Sequence[str] | None = None,
                  target: ModuleType | None = None) -> ModuleSpec | None:
        """Return Gymnasium's spec with a registering loader; None for any other module.

        Parameters
        ----------
        fullname : str
            Absolute name of the module being imported.
        path, target
            Passed on to the other finders unchanged.

        Returns
        -------
        importlib.machinery.ModuleSpec or None
            None (let the other finders work) unless ``fullname`` is ``"gymnasium"`` and
            another finder found it.
        """
        if fullname != GYMNASIUM:
            return None
        for finder in list(sys.meta_path):
            if finder is self or not hasattr(finder, "find_spec"):
                continue
            spec = finder.find_spec(fullname, path, target)
            if spec is not None:
                if spec.loader is not None and hasattr(spec.loader, "exec_module"):
                    spec.loader = _RegisteringLoader(spec.loader, self)
                return spec
        return None

    def remove(self) -> None:
        """Take this hook off :data:`sys.meta_path` (no error if already gone)."""
        with _lock:
            while self in sys.meta_path:
                sys.meta_path.remove(self)


def _installed_hook() -> _GymnasiumImportHook | None:
    """Return the hook currently on :data:`sys.meta_path`, if any."""
    for finder in sys.meta_path:
        if isinstance(finder, _GymnasiumImportHook):
            return finder
    return None


def register_when_gymnasium_loads() -> None:
    """Register the environments now if Gymnasium is loaded, else when it is imported.

    Idempotent: calling it again neither registers twice nor installs a second hook.
    """
    with _lock:
        pending = GYMNASIUM not in sys.modules
        if pending and _installed_hook() is None:
            sys.meta_path.insert(0, _GymnasiumImportHook())
    if not pending:
        register_envs()
