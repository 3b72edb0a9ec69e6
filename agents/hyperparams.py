"""Hyperparameters in rl-zoo3's YAML format: load, override, parse safely.

The files under ``agents/hyperparams/`` (``ppo.yml``, ``sac.yml``, ``td3.yml``) hold one
entry per env id, as rl-zoo3's own files do, so the same file trains with
``python -m agents.train`` and with ``python -m rl_zoo3.train --conf-file ...``. An entry
has rl-zoo3's keys -- ``n_timesteps``, ``policy``, ``n_envs``, ``normalize``,
``env_kwargs``, and for TD3 ``noise_type`` / ``noise_std`` -- and the algorithm's own
constructor arguments. Strings are read as rl-zoo3 reads them, without its ``eval``:

* ``policy_kwargs`` (and ``replay_buffer_kwargs``): ``"dict(net_arch=[64, 64],
  activation_fn=nn.Tanh, log_std_init=-1)"``, parsed with :mod:`ast`; only ``dict(...)``
  calls with keywords, literals, lists, tuples, dicts and ``nn.<Name>`` (a class of
  ``torch.nn``, also spelled ``th.nn.`` / ``torch.nn.``) are accepted;
* ``normalize``: ``true`` / ``false`` or ``"dict(norm_obs=True, norm_reward=False)"``
  (VecNormalize's arguments), with the algorithm's ``gamma`` as VecNormalize's, as
  rl-zoo3 does;
* ``learning_rate``, ``clip_range``, ``clip_range_vf``, ``delta_std``: a number or
  ``"lin_<float>"``, a schedule falling linearly from the value to 0 over training
  (rl-zoo3's ``SimpleLinearSchedule``, here SB3's ``LinearSchedule(value, 0, 1)``).

>>> from agents.hyperparams import load_hyperparams, parse_overrides, resolve
>>> hp = load_hyperparams("ppo", "PneumaGym/GainScheduling-v0",
...                       overrides={"n_steps": 64, "learning_rate": "lin_1e-3"})
>>> hp["n_steps"], hp["learning_rate"], hp["env_kwargs"]["suite"]
(64, 'lin_1e-3', 'train-v0')
>>> r = resolve(hp, "ppo")
>>> r.model_kwargs["learning_rate"](0.5), r.model_kwargs["policy_kwargs"]["log_std_init"]
(0.0005, -1.0)
>>> parse_overrides(["n_steps:128", "gamma:0.99", "normalize:false"])
{'n_steps': 128, 'gamma': 0.99, 'normalize': False}
"""

from __future__ import annotations

import ast
import copy
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: the algorithms with a hyperparameter file
ALGOS = ("ppo", "sac", "td3")
#: the folder of the packaged files ``<algo>.yml``
HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
#: keys whose value may be a ``lin_<float>`` schedule (as rl-zoo3's _preprocess_schedules)
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf", "delta_std")
#: keys holding a ``dict(...)`` string of keyword arguments
KWARGS_KEYS = ("policy_kwargs", "replay_buffer_kwargs")
#: keys of the zoo's format that are not arguments of the model
ZOO_KEYS = ("n_timesteps", "policy", "n_envs", "normalize", "env_kwargs", "noise_type",
            "noise_std")
#: the noise types rl-zoo3 builds from ``noise_type``
NOISE_TYPES = ("normal", "ornstein-uhlenbeck")


class HyperparamError(ValueError):
    """A hyperparameter file, entry or value that cannot be used (one-line message)."""


#: the range of each common hyperparameter, checked before anything is built:
#: key -> (whole number?, lowest, highest, lowest excluded?); None: no bound
RANGES: dict[str, tuple[bool, float | None, float | None, bool]] = {
    "learning_rate": (False, 0.0, None, True), "clip_range": (False, 0.0, None, True),
    "clip_range_vf": (False, 0.0, None, True), "delta_std": (False, 0.0, None, True),
    "gamma": (False, 0.0, 1.0, False), "gae_lambda": (False, 0.0, 1.0, False),
    "tau": (False, 0.0, 1.0, True), "vf_coef": (False, 0.0, None, False),
    "max_grad_norm": (False, 0.0, None, True), "target_kl": (False, 0.0, None, True),
    "target_policy_noise": (False, 0.0, None, False),
    "target_noise_clip": (False, 0.0, None, False),
    "n_steps": (True, 1, None, False), "batch_size": (True, 1, None, False),
    "n_epochs": (True, 1, None, False), "buffer_size": (True, 1, None, False),
    "learning_starts": (True, 0, None, False), "policy_delay": (True, 1, None, False),
    "gradient_steps": (True, -1, None, False), "sde_sample_freq": (True, -1, None, False),
    "target_update_interval": (True, 1, None, False),
    "stats_window_size": (True, 1, None, False),
}
#: keys of a model's constructor that the training sets itself
SET_BY_TRAINING = ("policy", "env", "seed", "device", "verbose", "tensorboard_log",
                   "action_noise", "_init_setup_model")


def default_conf_file(algo: str) -> Path:
    """The packaged hyperparameter file of ``algo``.

    Raises
    ------
    HyperparamError
        An algorithm without a file (naming the valid ones).
    """
    if algo not in ALGOS:
        raise HyperparamError(f"unknown algorithm {algo!r}; valid: {', '.join(ALGOS)}")
    return HYPERPARAMS_DIR / f"{algo}.yml"


def read_conf_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """All entries of a YAML hyperparameter file, env id -> entry.

    Raises
    ------
    HyperparamError
        A missing file, invalid YAML, or a top level that is not a mapping of mappings.
    """
    import yaml

    from pneuma_gym.toml_files import read_text

    path = Path(path)
    text = read_text(path, "hyperparameter file", HyperparamError, max_bytes=1 << 20)
    try:
        data = yaml.safe_load(text)
    except RecursionError:
        raise HyperparamError(f"{path} is nested too deeply") from None
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise HyperparamError(f"{path} is not valid YAML: {first}") from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise HyperparamError(f"{path} must map env ids to mappings of hyperparameters")
    return data


def load_hyperparams(algo: str, env_id: str, conf_file: str | Path | None = None,
                     overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The entry of ``env_id`` in a hyperparameter file, with overrides applied.

    Parameters
    ----------
    algo : {"ppo", "sac", "td3"}
    env_id : str
        A key of the file, e.g. ``"PneumaGym/GainScheduling-v0"``.
    conf_file : str, Path or None
        A YAML file in rl-zoo3's format; None for :func:`default_conf_file`.
    overrides : mapping or None
        Keys replacing the entry's (``env_kwargs`` replaces the whole dict, as rl-zoo3's
        ``--hyperparams`` does; merge env arguments with :func:`merge_env_kwargs`).

    Returns
    -------
    dict
        A deep copy of the entry, the values as in the file (strings not parsed yet:
        that is :func:`resolve`'s job), ``env_kwargs`` always present.

    Raises
    ------
    HyperparamError
        Unknown algorithm, unreadable file, or an env id without an entry (naming the
        ids the file has).
    """
    path = default_conf_file(algo) if conf_file is None else Path(conf_file)
    if algo not in ALGOS:
        raise HyperparamError(f"unknown algorithm {algo!r}; valid: {', '.join(ALGOS)}")
    entries = read_conf_file(path)
    if env_id not in entries:
        raise HyperparamError(f"{path} has no entry for {env_id!r}; valid ids: "
                              f"{', '.join(entries) or '(none)'}")
    hp = copy.deepcopy(entries[env_id])
    hp.update(copy.deepcopy(dict(overrides or {})))
    env_kwargs = hp.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise HyperparamError(f"env_kwargs of {env_id!r} must be a mapping, got {env_kwargs!r}")
    hp["env_kwargs"] = env_kwargs
    return hp


def merge_env_kwargs(hp: Mapping[str, Any], env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """``hp`` with ``env_kwargs`` merged over its ``env_kwargs`` (a new dict)."""
    out = copy.deepcopy(dict(hp))
    out["env_kwargs"] = {**out.get("env_kwargs", {}), **copy.deepcopy(dict(env_kwargs))}
    return out


def parse_value(text: str) -> Any:
    """A command-line value: a Python literal (``64``, ``1e-3``, ``[64, 64]``, ``'a'``),
    else a YAML scalar (``true``, ``null``), else the text itself (``lin_3e-4``,
    ``train-v0``, ``dict(net_arch=[32])``)."""
    import yaml

    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
        pass
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    return value if isinstance(value, (bool, type(None), int, float)) else text


def parse_overrides(items: Iterable[str]) -> dict[str, Any]:
    """``key:value`` strings (``--hyperparams`` / ``--env-kwargs``) as a dict.

    Values are read by :func:`parse_value`; the text after the first colon is the
    value (so ``base_gains:runs/a:b/best_gains.json`` keeps its colons).

    Raises
    ------
    HyperparamError
        An item without a colon or with an empty key.
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition(":")
        if not sep or not key.strip():
            raise HyperparamError(f"expected key:value, got {item!r}")
        out[key.strip()] = parse_value(value)
    return out


# --------------------------------------------------------------------------- parsing


def _nn_class(node: ast.expr, text: str) -> type:
    """The torch.nn class that ``nn.X`` / ``th.nn.X`` / ``torch.nn.X`` names."""
    parts: list[str] = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
    dotted = ".".join(reversed(parts))
    prefix, _, name = dotted.rpartition(".")
    if prefix not in ("nn", "th.nn", "torch.nn"):
        raise HyperparamError(f"{text!r}: only literals, dict(...) and nn.<Name> are "
                              f"allowed, got {dotted or ast.dump(node)}")
    from torch import nn

    cls = getattr(nn, name, None)
    if not (isinstance(cls, type) and issubclass(cls, nn.Module)):
        raise HyperparamError(f"{text!r}: torch.nn has no module class {name!r}")
    return cls


def _eval_node(node: ast.expr, text: str) -> Any:
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        value = _eval_node(node.operand, text)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return -value if isinstance(node.op, ast.USub) else value
    if isinstance(node, ast.List):
        return [_eval_node(e, text) for e in node.elts]
    if isinstance(node, ast.Tuple):
        return tuple(_eval_node(e, text) for e in node.elts)
    if isinstance(node, ast.Dict) and None not in node.keys:
        return {_eval_node(k, text): _eval_node(v, text)  # type: ignore[arg-type]
                for k, v in zip(node.keys, node.values, strict=True)}
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
            and node.func.id == "dict" and not node.args
            and all(k.arg is not None for k in node.keywords)):
        return {k.arg: _eval_node(k.value, text) for k in node.keywords}
    if isinstance(node, ast.Attribute):
        return _nn_class(node, text)
    raise HyperparamError(f"{text!r}: only literals, dict(...) and nn.<Name> are allowed, "
                          f"got {ast.unparse(node)!r}")


def parse_kwargs(text: str | Mapping[str, Any]) -> dict[str, Any]:
    """Keyword arguments written as rl-zoo3 writes them: ``"dict(a=1, b=[2])"``, a
    ``{...}`` literal, or already a mapping -- parsed with :mod:`ast`, never ``eval``.

    Raises
    ------
    HyperparamError
        Text that is not a ``dict(...)`` / ``{...}`` of allowed values.
    """
    if isinstance(text, Mapping):
        return dict(text)
    if not isinstance(text, str):
        raise HyperparamError(f"expected a dict(...) string, got {text!r}")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError:
        raise HyperparamError(f"{text!r} is not a Python expression") from None
    value = _eval_node(tree.body, text)
    if not isinstance(value, dict):
        raise HyperparamError(f"{text!r} must be a dict(...), got {type(value).__name__}")
    return value


def parse_schedule(key: str, value: Any) -> Any:
    """A number, or ``"lin_<float>"`` as SB3's ``LinearSchedule(value, 0.0, 1.0)``
    (``value * progress_remaining``, rl-zoo3's linear schedule).

    Raises
    ------
    HyperparamError
        Neither a number nor ``lin_<float>``.
    """
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return value
    if isinstance(value, str):
        kind, _, number = value.partition("_")
        try:
            start = float(number)
        except ValueError:
            start = None
        if kind == "lin" and start is not None:
            from stable_baselines3.common.utils import LinearSchedule

            return LinearSchedule(start, 0.0, 1.0)
        try:
            return float(value)  # "1e-3": PyYAML reads it as a string
        except ValueError:
            pass
    raise HyperparamError(f"{key} must be a number or lin_<float>, got {value!r}")


def _number(value: Any) -> Any:
    """A string that spells a number (PyYAML reads ``1e-3`` as a string) as the number."""
    if isinstance(value, str):
        try:
            return int(value)
        except ValueError:
            pass
        try:
            return float(value)
        except ValueError:
            return value
    return value


@dataclass
class Resolved:
    """A hyperparameter entry turned into what training needs.

    Attributes
    ----------
    n_timesteps : int
        Total environment steps (over all sub-envs).
    policy : str
        e.g. ``"MlpPolicy"``.
    n_envs : int
        Training sub-environments.
    normalize : bool
        Wrap the training env in ``VecNormalize``.
    normalize_kwargs : dict
        ``VecNormalize``'s arguments (``gamma`` from the algorithm's, as rl-zoo3).
    env_kwargs : dict
        Arguments of the env.
    noise : tuple of (str, float) or None
        ``(noise_type, noise_std)`` of the action noise (TD3, SAC), None without.
    model_kwargs : dict
        Arguments of the algorithm's constructor: schedules built, ``policy_kwargs``
        parsed.
    """

    n_timesteps: int
    policy: str
    n_envs: int
    normalize: bool
    normalize_kwargs: dict[str, Any]
    env_kwargs: dict[str, Any]
    noise: tuple[str, float] | None
    model_kwargs: dict[str, Any] = field(default_factory=dict)


def check_model_kwargs(algo: str, kwargs: Mapping[str, Any]) -> None:
    """The arguments of ``algo``'s constructor (after :func:`resolve`'s parsing): known
    names, finite numbers, and the ranges of :data:`RANGES`.

    Raises
    ------
    HyperparamError
        An argument the algorithm does not take (with the closest name), a NaN or an
        infinity, or a value outside its range -- before any env or model is built.
    """
    import inspect

    import stable_baselines3 as sb3

    from pneuma_gym.errors import did_you_mean

    cls = {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3}[algo]
    valid = [n for n in inspect.signature(cls.__init__).parameters
             if n not in ("self", *SET_BY_TRAINING)]
    for key, value in kwargs.items():
        if key not in valid:
            raise HyperparamError(f"{algo}: no hyperparameter {key!r}"
                                  f"{did_you_mean(key, valid)}; valid: {', '.join(valid)}")
        start = getattr(value, "initial_value", getattr(value, "start", value))  # schedules
        if isinstance(start, float) and not math.isfinite(start):
            raise HyperparamError(f"{key} must be finite, got {start!r}")
        if key not in RANGES or start is None or (key == "ent_coef"):
            continue
        whole, lo, hi, lo_open = RANGES[key]
        kind = "a whole number" if whole else "a number"
        if isinstance(start, bool) or not isinstance(start, int if whole else (int, float)):
            raise HyperparamError(f"{key} must be {kind}, got {start!r}")
        if (lo is not None and (start < lo or (lo_open and start == lo))) or (
                hi is not None and start > hi):
            low = "" if lo is None else f"{'(' if lo_open else '['}{lo:g}, "
            high = "inf)" if hi is None else f"{hi:g}]"
            raise HyperparamError(f"{key} = {start!r} is outside its range {low}{high}")


def _positive_int(key: str, value: Any) -> int:
    value = _number(value)
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise HyperparamError(f"{key} must be a whole number >= 1, got {value!r}")
    return value


def resolve(hp: Mapping[str, Any], algo: str) -> Resolved:
    """Parse an entry of :func:`load_hyperparams` the way rl-zoo3's ExperimentManager
    does (``_preprocess_hyperparams``), without ``eval``.

    Parameters
    ----------
    hp : mapping
        The entry (not modified).
    algo : {"ppo", "sac", "td3"}

    Returns
    -------
    Resolved

    Raises
    ------
    HyperparamError
        A missing ``n_timesteps``, a bad count, schedule, ``dict(...)`` string, noise type,
        or ``normalize`` value.
    """
    if algo not in ALGOS:
        raise HyperparamError(f"unknown algorithm {algo!r}; valid: {', '.join(ALGOS)}")
    hp = copy.deepcopy(dict(hp))
    if "n_timesteps" not in hp:
        raise HyperparamError("the entry has no n_timesteps")
    n_timesteps = _positive_int("n_timesteps", hp.pop("n_timesteps"))
    policy = hp.pop("policy", "MlpPolicy")
    n_envs = _positive_int("n_envs", hp.pop("n_envs", 1))
    env_kwargs = dict(hp.pop("env_kwargs", None) or {})
    normalize = hp.pop("normalize", False)
    if isinstance(normalize, bool):
        normalize_kwargs: dict[str, Any] = {}
    elif isinstance(normalize, (str, Mapping)):
        normalize_kwargs, normalize = parse_kwargs(normalize), True
    else:
        raise HyperparamError(f"normalize must be true, false or dict(...), got {normalize!r}")
    noise = None
    noise_type = hp.pop("noise_type", None)
    noise_std = hp.pop("noise_std", None)
    if noise_type is not None:
        noise_type = str(noise_type).strip()
        if noise_type not in NOISE_TYPES:
            raise HyperparamError(f"unknown noise_type {noise_type!r}; valid: "
                                  f"{', '.join(NOISE_TYPES)}")
        std = _number(noise_std)
        if isinstance(std, bool) or not isinstance(std, (int, float)) or std < 0:
            raise HyperparamError(f"noise_std must be a number >= 0, got {noise_std!r}")
        noise = (noise_type, float(std))
    for key in SCHEDULE_KEYS:
        if key in hp:
            hp[key] = parse_schedule(key, hp[key])
    for key in KWARGS_KEYS:
        if key in hp:
            try:
                hp[key] = parse_kwargs(hp[key])
            except HyperparamError as exc:
                raise HyperparamError(f"{key}: {exc}") from None
    if isinstance(hp.get("train_freq"), list):  # as rl-zoo3: [1, "episode"] -> tuple
        hp["train_freq"] = tuple(hp["train_freq"])
    for key, value in list(hp.items()):
        hp[key] = _number(value)
    if normalize and "gamma" in hp:
        normalize_kwargs["gamma"] = hp["gamma"]
    return Resolved(n_timesteps=n_timesteps, policy=str(policy), n_envs=n_envs,
                    normalize=bool(normalize), normalize_kwargs=normalize_kwargs,
                    env_kwargs=env_kwargs, noise=noise, model_kwargs=hp)
