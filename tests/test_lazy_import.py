"""The package imports lazily: the physics loads no Gymnasium, kernel-free modules hash
nothing, and the environments are registered whatever the import order.

Each case runs in a fresh interpreter (``sys.executable -c ...``): import state cannot be
undone inside the test process.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import pneuma_gym

ROOT = Path(__file__).resolve().parents[1]


def run(code: str) -> str:
    """Run ``code`` in a fresh interpreter importing this tree; return its stdout."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


@pytest.mark.parametrize("module", ["pneuma_gym", "pneuma_gym.plant", "pneuma_gym.params",
                                    "pneuma_gym.plant.layout", "pneuma_gym.kinematics"])
def test_importing_the_package_or_the_physics_loads_no_gymnasium(module: str) -> None:
    assert run(f"import sys, {module}; print('gymnasium' in sys.modules)") == "False"


def test_the_whole_physics_runs_without_gymnasium() -> None:
    code = ("import sys, numpy as np, pneuma_gym\n"
            "from pneuma_gym.plant import simulate_open_loop\n"
            "from pneuma_gym import rollout, evaluation, metrics, cost, paper, kinematics\n"
            "from pneuma_gym import scenarios, randomization\n"
            "from pneuma_gym.controllers import kernel, gains, cooperative_errors\n"
            "simulate_open_loop(np.zeros((3, 3)), 'ideal')\n"
            "print('gymnasium' in sys.modules)")
    assert run(code) == "False"


@pytest.mark.parametrize("module", ["pneuma_gym", "pneuma_gym.params",
                                    "pneuma_gym.plant.layout", "pneuma_gym.kinematics"])
def test_modules_without_kernels_do_not_run_the_cache_check(module: str) -> None:
    code = f"import sys, {module}; print('pneuma_gym.kernel_cache' in sys.modules)"
    assert run(code) == "False"


@pytest.mark.parametrize("module", ["pneuma_gym.plant.valve", "pneuma_gym.cost",
                                    "pneuma_gym.controllers.kernel",
                                    "pneuma_gym.rollout_kernel"])
def test_a_kernel_module_runs_the_cache_check_itself(module: str) -> None:
    code = (f"import sys, {module}; from pneuma_gym import kernel_cache as kc\n"
            "stamp = kc.PACKAGE_DIR / '__pycache__' / kc.STAMP_NAME\n"
            "print('pneuma_gym.kernel_cache' in sys.modules,"
            " stamp.read_text() == kc.kernel_sources_digest())")
    assert run(code) == "True True"


MAKE = ("env = gym.make('PneumaGym/GainTuning-v0'); "
        "print(type(env.unwrapped).__name__, sorted(i for i in gym.registry "
        "if i.startswith('PneumaGym/')))")
REGISTERED = ("GainTuningEnv ['PneumaGym/GainScheduling-v0', 'PneumaGym/GainTuning-v0', "
              "'PneumaGym/ValveControl-v0']")


@pytest.mark.parametrize("imports", [
    "import gymnasium as gym; import pneuma_gym",         # gymnasium first
    "import pneuma_gym; import gymnasium as gym",         # the package first
    "import pneuma_gym.plant; import gymnasium as gym",   # a subpackage first
    "import pneuma_gym.params; from gymnasium import spaces; import gymnasium as gym",
    "import pneuma_gym.envs; import gymnasium as gym",
    "import pneuma_gym, gymnasium as gym; import pneuma_gym.envs",
])
def test_the_environments_are_registered_whatever_the_import_order(imports: str) -> None:
    assert run(f"{imports}; {MAKE}") == REGISTERED


def test_make_with_the_module_prefix_in_a_fresh_process() -> None:
    code = ("import gymnasium as gym; "
            "env = gym.make('pneuma_gym:PneumaGym/GainTuning-v0'); "
            "print(type(env.unwrapped).__name__)")
    assert run(code) == "GainTuningEnv"


def test_the_import_hook_leaves_no_trace_after_gymnasium_loaded() -> None:
    code = ("import sys, pneuma_gym\n"
            "from pneuma_gym.envs.registration import _GymnasiumImportHook as H\n"
            "before = sum(isinstance(f, H) for f in sys.meta_path)\n"
            "pneuma_gym.envs.registration.register_when_gymnasium_loads()  # idempotent\n"
            "again = sum(isinstance(f, H) for f in sys.meta_path)\n"
            "import gymnasium\n"
            "after = sum(isinstance(f, H) for f in sys.meta_path)\n"
            "print(before, again, after, type(gymnasium.__loader__).__name__,"
            " type(gymnasium.__spec__.loader).__name__)")
    assert run(code) == "1 1 0 SourceFileLoader SourceFileLoader"


def test_public_names_load_lazily_and_are_listed() -> None:
    code = ("import sys, pneuma_gym\n"
            "print('pneuma_gym.rollout' in sys.modules, 'simulate' in dir(pneuma_gym),"
            " 'plant' in dir(pneuma_gym))\n"
            "from pneuma_gym.rollout import simulate\n"
            "print(pneuma_gym.simulate is simulate, 'pneuma_gym.rollout' in sys.modules)")
    assert run(code).split() == ["False", "True", "True", "True", "True"]


def test_every_public_name_resolves_and_dir_lists_it() -> None:
    for name in pneuma_gym.__all__:
        assert getattr(pneuma_gym, name) is not None
        assert name in dir(pneuma_gym)
    assert pneuma_gym.__version__ == "0.1.0"
    assert pneuma_gym.plant.simulate_open_loop is pneuma_gym.simulate_open_loop


def test_an_unknown_attribute_raises_attribute_error_naming_it() -> None:
    with pytest.raises(AttributeError, match=r"no attribute 'simulat'.*simulate"):
        _ = pneuma_gym.simulat
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = pneuma_gym.plant.nope
    assert not hasattr(pneuma_gym, "nope")


def test_a_public_name_that_is_also_a_submodule_stays_the_name() -> None:
    # `pack` is a function and the module pneuma_gym.plant.pack; loading the module (here
    # through openloop) must not turn `from pneuma_gym.plant import pack` into the module
    code = ("import importlib, pkgutil, types, pneuma_gym, pneuma_gym.plant as plant\n"
            "import pneuma_gym.plant.openloop\n"
            "for info in pkgutil.iter_modules(plant.__path__):\n"
            "    importlib.import_module(f'pneuma_gym.plant.{info.name}')\n"
            "from pneuma_gym.plant import pack\n"
            "from pneuma_gym.plant.pack import pack as packer\n"
            "modules = [n for p in (pneuma_gym, plant) for n in p.__all__\n"
            "           if isinstance(getattr(p, n), types.ModuleType)]\n"
            "print(pack is packer, modules)")
    assert run(code) == "True []"
