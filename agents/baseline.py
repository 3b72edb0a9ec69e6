"""The fixed controller an env works around: its J on a suite and its name in print.

An agent on a PneumaGym env is compared with the controller it would run without the
agent: the action that plays the env's base gains (``base_gains``, default hand-tuned;
GainScheduling and GainTuning: 0 in ``scale`` mode, the normalised base gains in
``absolute`` mode), no residual (ValveControl ``residual``), and for ValveControl
``direct`` the base controller itself (``base_controller`` with ``base_gains``), run by
:func:`pneuma_gym.protocol.evaluate_suite` -- not zero valve commands.
:func:`baseline_j` gives its J per case, :func:`baseline_name` says which gains it is,
for :mod:`agents.train` (beside every validation J) and :mod:`agents.evaluate`.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: env arguments that a suite replaces (dropped from the evaluation env's arguments)
SUITE_REPLACES = ("scenario", "plant", "randomization", "suite")

Policy = Callable[[np.ndarray], np.ndarray]


#: env arguments that only shape training (dropped from the evaluation env's arguments,
#: so that an evaluation's return is -reward_scale * J)
TRAINING_ONLY = ("action_rate_penalty", "reward")


def eval_env_kwargs(env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The training env's arguments without those a suite replaces and without those that
    only shape training (the action-rate penalty, GainTuning-v0's ``reward="log-cost"``):
    evaluations score J itself, the figure the tuners report."""
    return {k: v for k, v in env_kwargs.items()
            if k not in SUITE_REPLACES and k not in TRAINING_ONLY}


def play_suite(env_id: str, env_kwargs: Mapping[str, Any], suite: str,
               policy: Policy) -> np.ndarray:
    """Play every case of a suite once with a policy and return each case's J.

    The native vector env holds one sub-env per case, reset to case i with
    ``{"suite_case": i}``; all step together (one compiled call per step) until every
    case has ended; rewards are summed in float64.

    Parameters
    ----------
    env_id : str
        A PneumaGym id.
    env_kwargs : mapping
        Env arguments (those a suite replaces are dropped).
    suite : str
        A registered suite.
    policy : callable
        ``policy(obs) -> actions``: (n_cases, O) float32 -> (n_cases, A).

    Returns
    -------
    numpy.ndarray
        (n_cases,) J per case, in suite order: minus the episode return over
        ``env_kwargs["reward_scale"]`` (default 1).
    """
    import gymnasium as gym

    import pneuma_gym  # noqa: F401  (registers the ids)
    from pneuma_gym.protocol import get_suite

    n = len(get_suite(suite))
    kw = eval_env_kwargs(env_kwargs)
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                       suite=suite, **kw).unwrapped
    obs, _ = vec.reset_envs(range(n), options=[{"suite_case": i} for i in range(n)])
    returns = np.zeros(n)
    running = np.ones(n, dtype=bool)
    while running.any():
        obs, reward, terminated, truncated, _ = vec.step(np.asarray(policy(obs)))
        returns[running] += reward[running]
        running &= ~(terminated | truncated)
    vec.close()
    return -returns / float(env_kwargs.get("reward_scale", 1.0))


def baseline_j(env_id: str, env_kwargs: Mapping[str, Any], suite: str) -> np.ndarray:
    """J per case of the fixed controller the env works around (see the module doc).

    Parameters
    ----------
    env_id, env_kwargs, suite
        As :func:`play_suite`.

    Returns
    -------
    numpy.ndarray
        (n_cases,) J per case, in suite order.
    """
    import gymnasium as gym

    import pneuma_gym  # noqa: F401
    from pneuma_gym.controllers.gains import layout_for
    from pneuma_gym.envs.controller_configs import resolve_base_gains
    from pneuma_gym.protocol import evaluate_suite

    kw = eval_env_kwargs(env_kwargs)
    task = gym.make(env_id, suite=suite, **kw).unwrapped.task
    if getattr(task, "mode", None) == "direct":  # ValveControl without a controller
        controller = kw.get("base_controller", "cooperative")
        gains = resolve_base_gains(kw.get("base_gains"), layout_for(controller, "shared"))
        return evaluate_suite(controller, gains, suite, options=kw.get("options"),
                              weights=kw.get("weights"), solver=kw.get("solver")).per_case[0]
    if hasattr(task, "actions"):  # the gain envs: the action that plays the base gains
        action = task.actions.base_action()
    else:  # ValveControl residual: no residual
        action = np.zeros(task.action_space.shape)
    action = np.asarray(action, dtype=float)  # float64: float32 gains shift J by ~1e-6
    return play_suite(env_id, env_kwargs, suite,
                      lambda obs: np.broadcast_to(action, (obs.shape[0], *action.shape)))


def env_defaults(env_id: str) -> dict[str, Any]:
    """The default of every keyword argument of a PneumaGym env's constructor."""
    import gymnasium as gym

    import pneuma_gym  # noqa: F401  (registers the ids)

    creator = gym.envs.registration.load_env_creator(gym.spec(env_id).entry_point)
    return {k: p.default for k, p in inspect.signature(creator).parameters.items()
            if p.default is not inspect.Parameter.empty}


def _gains_text(controller: str, base_gains: Any) -> str:
    if base_gains is None:
        return f"hand-tuned {controller} gains"
    if isinstance(base_gains, str | Path):
        return f"{controller} gains of {base_gains}"
    if isinstance(base_gains, Sequence):
        try:
            return f"{controller} gains " + ", ".join(f"{float(g):.4g}" for g in base_gains)
        except (TypeError, ValueError):
            pass
    return f"{controller} gains {base_gains!r}"


def baseline_name(env_id: str, env_kwargs: Mapping[str, Any]) -> str:
    """Which fixed controller :func:`baseline_j` plays, in a few words.

    ``"base gains of the env (hand-tuned cooperative gains)"`` for GainScheduling and
    GainTuning; ``"base controller without residual (...)"`` for ValveControl in residual
    mode, ``"base controller (...)"`` in direct mode. The gains are named as the
    ``base_gains`` argument gives them: hand-tuned (none given), the file they come from,
    or their values.
    """
    kw = {**env_defaults(env_id), **dict(env_kwargs)}
    if "base_controller" in kw:  # ValveControl
        gains = _gains_text(str(kw["base_controller"]), kw.get("base_gains"))
        if kw.get("mode") == "residual":
            return f"base controller without residual ({gains})"
        return f"base controller ({gains})"
    return f"base gains of the env ({_gains_text(str(kw.get('controller')), kw.get('base_gains'))})"


def baseline_label(env_id: str) -> str:
    """The baseline in two words: ``"base controller"`` (ValveControl) or ``"base gains"``."""
    return "base controller" if "base_controller" in env_defaults(env_id) else "base gains"


def relative_change(value: float, reference: float) -> str:
    """``value`` against ``reference`` as a signed percentage, e.g. ``"-2.0 %"``."""
    return f"{100.0 * (value - reference) / reference:+.1f} %"
