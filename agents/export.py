"""Export a trained agent's deterministic policy for a rig: ONNX, or plain numpy.

    python -m agents.export runs/agents/ValveControl-v0-ppo-0 --format onnx --out policy.onnx
    python -m agents.export runs/agents/ValveControl-v0-ppo-0 --format numpy --out policy.npz

Writes the policy of the run's best (default) or final model with the VecNormalize
observation statistics saved beside it folded in: raw observation in (float32, the env's
channels), action in the env's units out, after the step stable-baselines3 takes between
the network and ``env.step`` (PPO: clipped to the action bounds; SAC: tanh, then
rescaled from [-1, 1] to the bounds; TD3: rescaled). ``--format onnx``: an ONNX graph
(input ``obs`` (batch, O), output ``action`` (batch, A)), run by onnxruntime;
``--format numpy``: the weights in an ``.npz`` for the plain-numpy forward pass of
:mod:`agents.deploy` (no torch, no onnxruntime).

Beside the policy go its sheet, ``<out>.json`` and ``<out>.md``: every observation
channel's index, name, unit, scale and how to compute it on a rig; the action's meaning,
units and bounds; the decision interval; the base controller, its options and gains; the
env id and arguments; the training run (spec, hyperparameters, versions, SHA-256 of its
files, the training suite's fingerprint).

User errors (no run folder, an unknown format, a run without the model, an output path
of the wrong suffix) exit with status 2 and a one-line message.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from agents.deploy import NPZ_VERSION
from agents.evaluate import MODEL_FILES as FILES
from agents.evaluate import load_model
from agents.train import TrainError

FORMATS = ("onnx", "numpy")
SUFFIX = {"onnx": ".onnx", "numpy": ".npz"}
#: the ONNX opset of the exported graphs
OPSET = 17
SHEET_VERSION = 1


class ExportError(TrainError):
    """A user error of the export (one-line message)."""


# --------------------------------------------------------------------------- the graph


@dataclasses.dataclass(frozen=True)
class Normalization:
    """The observation normalisation of a policy: ``clip((obs - mean) / std, -clip,
    clip)`` in float64, then float32; identity (0, 1, inf) without statistics.

    Attributes
    ----------
    mean, var : ndarray, shape (O,), float64
    epsilon : float
    clip_obs : float
    """

    mean: np.ndarray
    var: np.ndarray
    epsilon: float
    clip_obs: float

    @property
    def std(self) -> np.ndarray:
        """(O,) ``sqrt(var + epsilon)``, float64."""
        return np.sqrt(self.var + self.epsilon)

    @classmethod
    def of(cls, stats: Any, n_obs: int) -> Normalization:
        """Of VecNormalize statistics (None, or ``norm_obs`` off: the identity)."""
        if stats is None or not stats.norm_obs:
            return cls(np.zeros(n_obs), np.ones(n_obs), 0.0, float("inf"))
        rms = stats.obs_rms
        if not hasattr(rms, "mean"):
            raise ExportError("dict observations are not supported")
        return cls(np.asarray(rms.mean, dtype=np.float64), np.asarray(rms.var, np.float64),
                   float(stats.epsilon), float(stats.clip_obs))


def policy_parts(model: Any) -> tuple[Any, str]:
    """The network from observation to the pre-transform action and its output transform.

    Returns
    -------
    trunk : torch.nn.Sequential
        Features extractor (flatten), hidden layers and action layer of the
        deterministic path of ``model``'s policy (the model's own modules).
    output : {"clip", "tanh_rescale", "rescale"}
        What SB3's ``predict`` does after it (:mod:`agents.deploy`).

    Raises
    ------
    ExportError
        A policy of another kind (not PPO, SAC or TD3 on a Box action space), or gSDE.
    """
    from gymnasium import spaces
    from stable_baselines3 import PPO, SAC, TD3
    from torch import nn

    policy = model.policy
    if not isinstance(policy.action_space, spaces.Box):
        raise ExportError("only Box action spaces can be exported")
    if getattr(model, "use_sde", False):
        raise ExportError("policies trained with gSDE (use_sde) cannot be exported")
    if isinstance(model, PPO):
        extractor = policy.pi_features_extractor
        trunk = nn.Sequential(extractor, policy.mlp_extractor.policy_net, policy.action_net)
        if policy.squash_output:
            raise ExportError("PPO with squash_output cannot be exported")
        output = "clip"
    elif isinstance(model, SAC):
        actor = policy.actor
        trunk = nn.Sequential(actor.features_extractor, actor.latent_pi, actor.mu)
        output = "tanh_rescale"
    elif isinstance(model, TD3):
        actor = policy.actor
        trunk = nn.Sequential(actor.features_extractor, actor.mu)
        output = "rescale"
    else:
        raise ExportError(f"cannot export a {type(model).__name__} policy")
    return trunk, output


def _flat_modules(module: Any) -> list[Any]:
    from torch import nn

    if isinstance(module, nn.Sequential):
        return [m for child in module for m in _flat_modules(child)]
    return [module]


def numpy_arrays(model: Any, stats: Any) -> dict[str, np.ndarray]:
    """The arrays of the ``.npz`` policy (:class:`agents.deploy.NumpyPolicy`).

    Raises
    ------
    ExportError
        A layer the numpy forward pass does not know.
    """
    from stable_baselines3.common.torch_layers import FlattenExtractor
    from torch import nn

    trunk, output = policy_parts(model)
    space = model.policy.action_space
    n_obs = int(np.prod(model.policy.observation_space.shape))
    norm = Normalization.of(stats, n_obs)
    arrays: dict[str, np.ndarray] = {
        "version": np.array(NPZ_VERSION), "obs_mean": norm.mean, "obs_std": norm.std,
        "clip_obs": np.array(norm.clip_obs), "output": np.array(output),
        "action_low": np.asarray(space.low, dtype=np.float32).ravel(),
        "action_high": np.asarray(space.high, dtype=np.float32).ravel()}
    names = {nn.Tanh: "tanh", nn.ReLU: "relu", nn.ELU: "elu", nn.LeakyReLU: "leaky_relu",
             nn.Identity: "identity"}
    n = 0
    for m in _flat_modules(trunk):
        if isinstance(m, FlattenExtractor | nn.Flatten):
            continue
        if isinstance(m, nn.Linear):
            arrays[f"w{n}"] = m.weight.detach().numpy().astype(np.float32)
            bias = m.bias.detach().numpy() if m.bias is not None else np.zeros(m.out_features)
            arrays[f"b{n}"] = bias.astype(np.float32)
            arrays[f"act{n}"], arrays[f"slope{n}"] = np.array("identity"), np.array(0.0)
            n += 1
        elif type(m) in names and n > 0:
            if str(arrays[f"act{n - 1}"]) != "identity":
                raise ExportError("two activations in a row cannot be exported")
            if isinstance(m, nn.ELU) and m.alpha != 1.0:
                raise ExportError("ELU with alpha != 1 cannot be exported to numpy")
            arrays[f"act{n - 1}"] = np.array(names[type(m)])
            arrays[f"slope{n - 1}"] = np.array(float(getattr(m, "negative_slope", 0.0)))
        else:
            raise ExportError(f"the numpy forward pass has no {type(m).__name__} layer")
    arrays["n_layers"] = np.array(n)
    return arrays


def deployable_module(model: Any, stats: Any) -> Any:
    """A torch module: raw observations (n, O) float32 -> actions (n, A) float32, the
    statistics and SB3's output transform folded in (what the ONNX graph holds)."""
    import torch
    from torch import nn

    trunk, output = policy_parts(model)
    space = model.policy.action_space
    n_obs = int(np.prod(model.policy.observation_space.shape))
    norm = Normalization.of(stats, n_obs)

    class Deployable(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.trunk = trunk
            self.register_buffer("mean", torch.as_tensor(norm.mean, dtype=torch.float64))
            self.register_buffer("std", torch.as_tensor(norm.std, dtype=torch.float64))
            self.register_buffer("low", torch.as_tensor(space.low, dtype=torch.float32))
            self.register_buffer("high", torch.as_tensor(space.high, dtype=torch.float32))
            self.clip = norm.clip_obs

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            z = (obs.to(torch.float64) - self.mean) / self.std
            if np.isfinite(self.clip):
                z = torch.clamp(z, -self.clip, self.clip)
            h = self.trunk(z.to(torch.float32))
            if output == "clip":
                return torch.maximum(torch.minimum(h, self.high), self.low)
            if output == "tanh_rescale":
                h = torch.tanh(h)
            return self.low + 0.5 * (h + 1.0) * (self.high - self.low)

    return Deployable().eval()


def write_onnx(model: Any, stats: Any, path: Path) -> None:
    """The ONNX graph of :func:`deployable_module` (batch axis dynamic), by torch's
    TorchScript exporter (``dynamo=False``: the dynamo exporter needs onnxscript)."""
    import warnings

    import torch

    try:
        import onnx  # noqa: F401  (torch.onnx needs it)
    except ImportError:
        raise ExportError("--format onnx needs onnx: pip install -e '.[export]'") from None
    module = deployable_module(model, stats)
    n_obs = int(np.prod(model.policy.observation_space.shape))
    dummy = torch.zeros((1, n_obs), dtype=torch.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
        torch.onnx.export(module, (dummy,), str(path), input_names=["obs"],
                          output_names=["action"], opset_version=OPSET, dynamo=False,
                          dynamic_axes={"obs": {0: "batch"}, "action": {0: "batch"}})


# --------------------------------------------------------------------------- the sheet


def _sha256(path: Path) -> str | None:
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None


def _jsonable(value: Any) -> Any:
    return json.loads(json.dumps(value, default=lambda v: v.tolist() if hasattr(v, "tolist")
                                 else str(v)))


def _options(options: Any, controller: str) -> dict[str, Any]:
    from pneuma_gym.controllers.config import CooperativeOptions, PIDOptions

    if options is None:
        options = CooperativeOptions() if controller == "cooperative" else PIDOptions()
    return _jsonable(dataclasses.asdict(options))


def _gains_table(layout: Any, gains: np.ndarray) -> list[dict[str, Any]]:
    return [{"name": s.name, "value": float(g), "unit": s.unit, "lower": float(s.lo),
             "upper": float(s.hi)} for s, g in zip(layout.specs, gains, strict=True)]


def env_contract(env_id: str, env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """What a rig must reproduce of an env: observation channels, action, decision
    interval, base controller (the ``observation``, ``action``, ``timing`` and
    ``base_controller`` parts of the sheet).

    Raises
    ------
    ExportError
        Env arguments the env rejects.
    """
    import gymnasium as gym

    import pneuma_gym  # noqa: F401  (registers the ids)
    from pneuma_gym.controllers.gains import layout_for
    from pneuma_gym.envs.controller_configs import resolve_base_gains
    from pneuma_gym.envs.features import describe_channel

    try:
        env = gym.make(env_id, **dict(env_kwargs))
    except (ValueError, TypeError, OSError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ExportError(f"the run's env arguments: {first}") from None
    task = env.unwrapped.task
    config = task.config
    dt = float(task.solver.control_period)
    channels = [{"index": i, **describe_channel(n)}
                for i, n in enumerate(task.observation_names)]
    space = task.action_space
    low, high = space.low.astype(float).tolist(), space.high.astype(float).tolist()
    interval = config.decision_interval_s
    timing = {"control_period_s": dt,
              "decision_interval_s": None if interval is None else float(interval),
              "ticks_per_decision": None if interval is None else int(task.ticks),
              "preview_intervals": int(getattr(task, "preview", 0))}
    if hasattr(task, "actions"):  # the gain envs
        layout, acts = task.layout, task.actions
        if acts.mode == "scale":
            rule = (f"gain = clip(base_gain * {acts.max_scale:g} ** a, lower, upper); a = 0 "
                    "plays the base gains")
        else:
            rule = ("gain = exp(ln lower + (a + 1) / 2 (ln upper - ln lower)): the "
                    "normalised gain on the log scale of the bounds")
        when = ("for the whole trajectory (one decision per episode)" if interval is None
                else f"for the next {interval:g} s, bumpless (the controller keeps its memory)")
        components = [{"index": i, "meaning": f"gain {s.name} of the {layout.controller} "
                       f"controller", "unit": s.unit} for i, s in enumerate(layout.specs)]
        action = {"kind": f"gains ({acts.mode} mode)", "rule": f"{rule}; set {when}",
                  "components": components}
        base = {"controller": layout.controller, "layout": layout.layout,
                "role": "the controller whose gains the actions set",
                "gains": _gains_table(layout, acts.base_gains),
                "options": _options(config.options, layout.controller)}
    else:  # ValveControl
        controller = env_kwargs.get("base_controller", "cooperative")
        layout = layout_for(controller, "shared")
        gains = resolve_base_gains(env_kwargs.get("base_gains"), layout)
        if task.mode == "residual":
            rule = (f"every control tick of the interval, valve command u_v = clip(u_base_v + "
                    f"{task.residual_scale:g} * a_v, -1, 1), u_base the base controller's "
                    "command from the measured positions")
            kind, role = "residual valve commands", "runs every control tick under the residual"
        else:
            rule = "valve command u_v = a_v, held over the interval"
            kind, role = "valve commands", "unused (direct mode); the evaluation's baseline"
        components = [{"index": v - 1, "meaning": f"valve {v}", "unit": "command (1 = 5 V "
                       "from the 5 V null; u = (V - 5 V) / 5 V; u > 0 extends)"}
                      for v in range(1, 4)]
        action = {"kind": f"{kind} ({task.mode} mode)", "rule": rule,
                  "components": components}
        base = {"controller": controller, "layout": "shared", "role": role,
                "gains": _gains_table(layout, gains),
                "options": _options(config.options, controller)}
    for c, lo, hi in zip(action["components"], low, high, strict=True):
        c["low"], c["high"] = lo, hi
    plant = env.unwrapped.base_plant
    env.close()
    return {
        "observation": {
            "shape": [len(channels)], "dtype": "float32",
            "rule": "Each channel is its quantity in its unit divided by its scale, then "
                    "clipped to [-10, 10] (NaN reads 0)",
            "state_source": "The simulator computes positions, velocities and pressures "
                            "from its true state (noise-free); the base controller alone "
                            "reads the noisy position sensors. A rig supplies its best "
                            "estimates (filtered positions, a velocity estimate, pressure "
                            "transducers).",
            "pressures_pa": {"atmospheric": float(plant.supply.atmospheric_pressure),
                             "supply": float(plant.supply.pressure)},
            "channels": channels},
        "action": {"shape": list(space.shape), "dtype": "float32", **action},
        "timing": timing,
        "base_controller": base,
    }


def _suite_fingerprint(env_kwargs: Mapping[str, Any]) -> dict[str, str] | None:
    suite = env_kwargs.get("suite")
    if not isinstance(suite, str):
        return None
    from pneuma_gym.protocol.fingerprints import fingerprint

    return {"suite": suite, "fingerprint": fingerprint(suite)}


def policy_sheet(run_dir: Path, which: str, config: Mapping[str, Any], model: Any,
                 stats: Any, policy_file: Path, fmt: str) -> dict[str, Any]:
    """The JSON sheet of an exported policy (see the module doc)."""
    import stable_baselines3
    import torch

    spec = config["spec"]
    env_kwargs = dict(config["hyperparams"].get("env_kwargs") or {})
    _, output = policy_parts(model)
    n_obs = int(np.prod(model.policy.observation_space.shape))
    norm = Normalization.of(stats, n_obs)
    model_file, stats_file = (run_dir / f for f in FILES[which])
    training: dict[str, Any] = {
        "run_dir": str(run_dir), "which": which, "algo": spec["algo"], "spec": spec,
        "hyperparams": config["hyperparams"], "conf_file": config.get("conf_file"),
        "versions": {**config.get("versions", {}), "torch": torch.__version__,
                     "stable_baselines3_export": stable_baselines3.__version__},
        "sha256": {"config.json": _sha256(run_dir / "config.json"),
                   model_file.name: _sha256(model_file),
                   stats_file.name: _sha256(stats_file)},
        "timesteps": int(model.num_timesteps),
        "train_suite": _suite_fingerprint(env_kwargs)}
    for name in ("result.json", "best.json"):
        if (run_dir / name).is_file():
            training[name.removesuffix(".json")] = json.loads((run_dir / name).read_text())
    return _jsonable({
        "sheet_version": SHEET_VERSION,
        "policy": {
            "file": policy_file.name, "format": fmt, "sha256": _sha256(policy_file),
            "deterministic": True,
            "input": {"name": "obs", "shape": ["batch", n_obs], "dtype": "float32",
                      "what": "raw observations (the channels below, unnormalised)"},
            "output": {"name": "action", "shape": ["batch", *model.policy.action_space.shape],
                       "dtype": "float32", "what": "actions in the env's units"},
            "normalization": {
                "folded_in": True, "formula": "clip((obs - mean) / sqrt(var + epsilon), "
                                              "-clip_obs, clip_obs), float64, then float32",
                "mean": norm.mean, "var": norm.var, "epsilon": norm.epsilon,
                "clip_obs": norm.clip_obs if np.isfinite(norm.clip_obs) else None},
            "output_transform": output,
            "runtime": ("onnxruntime (agents.deploy.OnnxPolicy)" if fmt == "onnx" else
                        "numpy (agents.deploy.NumpyPolicy; the .npz layout is documented "
                        "there)")},
        "env": {"id": spec["env_id"], "kwargs": env_kwargs},
        **env_contract(spec["env_id"], env_kwargs),
        "training": training,
    })


def sheet_markdown(sheet: Mapping[str, Any]) -> str:
    """The sheet as a markdown page for the rig's engineers."""
    pol, obs, act, tim, base = (sheet[k] for k in ("policy", "observation", "action",
                                                     "timing", "base_controller"))
    tr = sheet["training"]
    lines = [f"# Policy sheet: {sheet['env']['id']} ({tr['algo']}, {tr['which']} model)", "",
             f"Policy file `{pol['file']}` ({pol['format']}, sha256 `{pol['sha256']}`): "
             f"input `{pol['input']['name']}` {pol['input']['shape']} float32, the raw "
             f"observation below; output `{pol['output']['name']}` "
             f"{pol['output']['shape']} float32, the action in the env's units. The "
             "observation normalisation of the training is folded in "
             f"({pol['normalization']['formula']}); output transform "
             f"`{pol['output_transform']}`. Runtime: {pol['runtime']}.", "",
             "## Timing", ""]
    if tim["decision_interval_s"] is None:
        lines.append(f"One decision per trajectory, before it starts; control period "
                     f"{tim['control_period_s'] * 1e3:g} ms.")
    else:
        lines.append(f"One decision every {tim['decision_interval_s'] * 1e3:g} ms "
                     f"({tim['ticks_per_decision']} control ticks of "
                     f"{tim['control_period_s'] * 1e3:g} ms), the first at tick 0; the "
                     "observation is taken at the start of the interval, the action held "
                     "over it (the last interval of a trajectory may be shorter).")
    lines += ["", "## Observation", "", obs["rule"] + ".", "", obs["state_source"], "",
              f"Pressures of the nominal plant: atmospheric "
              f"{obs['pressures_pa']['atmospheric']:g} Pa, supply "
              f"{obs['pressures_pa']['supply']:g} Pa (absolute).", "",
              "| index | name | quantity | unit | scale | how to compute |",
              "|---|---|---|---|---|---|"]
    lines += [f"| {c['index']} | `{c['name']}` | {c['quantity']} | {c['unit']} | "
              f"{c['scale']:g} | {c['compute']} |" for c in obs["channels"]]
    lines += ["", "## Action", "", f"{act['kind']}: {act['rule']}.", "",
              "| index | meaning | unit | low | high |", "|---|---|---|---|---|"]
    lines += [f"| {c['index']} | {c['meaning']} | {c['unit']} | {c['low']:g} | "
              f"{c['high']:g} |" for c in act["components"]]
    lines += ["", "## Base controller", "",
              f"{base['controller']} ({base['layout']} gains): {base['role']}. Options: "
              + ", ".join(f"{k} = {v}" for k, v in base["options"].items()) + ".", "",
              "| gain | value | unit | lower | upper |", "|---|---|---|---|---|"]
    lines += [f"| {g['name']} | {g['value']:.6g} | {g['unit']} | {g['lower']:g} | "
              f"{g['upper']:g} |" for g in base["gains"]]
    lines += ["", "## Env", "", f"`{sheet['env']['id']}` with",
              "", "```json", json.dumps(sheet["env"]["kwargs"], indent=2), "```", "",
              "## Training run", "",
              f"`{tr['run_dir']}` ({tr['which']} model, {tr['timesteps']} steps), "
              f"versions {tr['versions']}.", ""]
    lines += [f"* sha256 of `{k}`: `{v}`" for k, v in tr["sha256"].items() if v]
    if tr.get("train_suite"):
        lines.append(f"* training suite `{tr['train_suite']['suite']}`, fingerprint "
                     f"`{tr['train_suite']['fingerprint']}`")
    if tr.get("best"):
        lines.append(f"* best validation J {tr['best']['val_j']:.6g} at step "
                     f"{tr['best']['timesteps']}")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- export


def sheet_paths(out: Path) -> tuple[Path, Path]:
    """The JSON and markdown sheet beside a policy file."""
    return out.with_suffix(".json"), out.with_suffix(".md")


def export(run_dir: str | Path, fmt: str, out: str | Path,
           which: str = "best") -> tuple[Path, Path, Path]:
    """Export a run's deterministic policy and write its sheet beside it.

    Parameters
    ----------
    run_dir : str or Path
        A run folder of :mod:`agents.train`.
    fmt : {"onnx", "numpy"}
    out : str or Path
        The policy file: ``.onnx`` or ``.npz`` (its parent folder is made).
    which : {"best", "final"}

    Returns
    -------
    tuple of Path
        The policy file, ``<out>.json`` and ``<out>.md``.

    Raises
    ------
    ExportError, TrainError
        An unknown format, a wrong suffix, not a run folder, no model, a policy that
        cannot be exported.
    """
    from pneuma_gym.errors import unknown_choice

    if fmt not in FORMATS:
        raise ExportError(unknown_choice("format", str(fmt), FORMATS))
    out = Path(out)
    if out.suffix != SUFFIX[fmt]:
        raise ExportError(f"--out of --format {fmt} must end in {SUFFIX[fmt]}, got {out}")
    run = Path(run_dir)
    config, model, stats = load_model(run, which)
    out.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "onnx":
        write_onnx(model, stats, out)
    else:
        np.savez(out, **numpy_arrays(model, stats))
    sheet = policy_sheet(run, which, config, model, stats, out, fmt)
    json_path, md_path = sheet_paths(out)
    json_path.write_text(json.dumps(sheet, indent=2) + "\n")
    md_path.write_text(sheet_markdown(sheet))
    return out, json_path, md_path


def main(argv: list[str] | None = None) -> int:
    """Export a policy from the command line.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; ``sys.argv[1:]`` if None.

    Returns
    -------
    int
        0, or 2 for a user error (one line on stderr).
    """
    p = argparse.ArgumentParser(prog="python -m agents.export", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", type=Path, help="run folder written by agents.train")
    p.add_argument("--format", default="onnx", help="onnx (default) or numpy")
    p.add_argument("--out", type=Path, default=None,
                   help="policy file (default <run>/policy.onnx or <run>/policy.npz)")
    p.add_argument("--which", default="best",
                   help="best (lowest validation J, default) or final model")
    args = p.parse_args(argv)
    try:
        fmt = args.format
        if fmt not in FORMATS:
            from pneuma_gym.errors import unknown_choice

            raise ExportError(unknown_choice("format", str(fmt), FORMATS))
        out = args.out if args.out is not None else args.run / f"policy{SUFFIX[fmt]}"
        paths = export(args.run, fmt, out, args.which)
    except TrainError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {paths[0]} and its sheet {paths[1]}, {paths[2]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["ExportError", "export", "load_model", "main", "numpy_arrays", "policy_sheet"]
