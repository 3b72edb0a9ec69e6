"""Run a policy that :mod:`agents.export` wrote, without torch or stable-baselines3.

Both forms map raw observations (n, O) float32 -- the env's channels, in the order of the
policy sheet -- to actions (n, A) float32 in the env's units, with the training's
observation normalisation folded in:

1. ``z = clip((obs - mean) / std, -clip_obs, clip_obs)`` in float64, cast to float32
   (``std = sqrt(var + epsilon)`` of the VecNormalize statistics; VecNormalize's own
   arithmetic);
2. the network's layers, float32: ``h = act(h @ W.T + b)``;
3. the output transform between the network and ``env.step``: ``"clip"`` (PPO: clipped
   to the action bounds), ``"tanh_rescale"`` (SAC: ``low + 0.5 (tanh(h) + 1) (high -
   low)``) or ``"rescale"`` (TD3, whose network ends in tanh: ``low + 0.5 (h + 1) (high -
   low)``).

:class:`NumpyPolicy` reads the ``.npz`` of ``--format numpy`` (numpy only);
:class:`OnnxPolicy` runs the ``.onnx`` of ``--format onnx`` with onnxruntime on one
thread. :func:`load_policy` picks by suffix.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

#: the output transforms (see the module doc)
OUTPUTS = ("clip", "tanh_rescale", "rescale")
#: activations the numpy forward pass knows
ACTIVATIONS = ("identity", "tanh", "relu", "elu", "leaky_relu")
#: version of the ``.npz`` layout
NPZ_VERSION = 1


class PolicyFileError(ValueError):
    """An exported policy file that is missing, unreadable or not of agents.export."""


def _activate(h: np.ndarray, name: str, slope: float) -> np.ndarray:
    if name == "tanh":
        return np.tanh(h)
    if name == "relu":
        return np.maximum(h, np.float32(0.0))
    if name == "elu":
        return np.where(h > 0, h, np.expm1(h)).astype(np.float32)
    if name == "leaky_relu":
        return np.where(h >= 0, h, h * np.float32(slope)).astype(np.float32)
    return h


class NumpyPolicy:
    """The plain-numpy forward pass of an exported policy.

    Parameters
    ----------
    arrays : mapping of str to ndarray
        The arrays of the ``.npz`` (:func:`agents.export.numpy_arrays` writes them):
        ``version`` (:data:`NPZ_VERSION`), ``obs_mean``, ``obs_std`` (O,) float64,
        ``clip_obs`` (), ``n_layers`` (), per layer i ``w{i}`` (out, in) and ``b{i}``
        (out,) float32, ``act{i}`` (name) and ``slope{i}`` (), ``output`` (name),
        ``action_low``, ``action_high`` (A,) float32.

    Raises
    ------
    PolicyFileError
        Another layout version, a missing array, an unknown activation or output
        transform, shapes that do not chain.
    """

    def __init__(self, arrays: Mapping[str, np.ndarray]) -> None:
        version = int(arrays["version"]) if "version" in arrays else None
        if version != NPZ_VERSION:
            raise PolicyFileError(f"the policy arrays are of layout version {version}, this "
                                  f"runtime reads {NPZ_VERSION} (not written by agents.export?)")
        try:
            self.mean = np.asarray(arrays["obs_mean"], dtype=np.float64)
            self.std = np.asarray(arrays["obs_std"], dtype=np.float64)
            self.clip_obs = float(arrays["clip_obs"])
            n = int(arrays["n_layers"])
            self.layers = [(np.asarray(arrays[f"w{i}"], dtype=np.float32),
                            np.asarray(arrays[f"b{i}"], dtype=np.float32),
                            str(arrays[f"act{i}"]), float(arrays[f"slope{i}"]))
                           for i in range(n)]
            self.output = str(arrays["output"])
            self.low = np.asarray(arrays["action_low"], dtype=np.float32)
            self.high = np.asarray(arrays["action_high"], dtype=np.float32)
        except KeyError as exc:
            raise PolicyFileError(f"the policy arrays lack {exc.args[0]!r} (not written by "
                                  "agents.export?)") from None
        if self.output not in OUTPUTS:
            raise PolicyFileError(f"unknown output transform {self.output!r}")
        width = self.mean.shape[0]
        for i, (w, b, act, _) in enumerate(self.layers):
            if act not in ACTIVATIONS:
                raise PolicyFileError(f"layer {i}: unknown activation {act!r}")
            if w.ndim != 2 or w.shape[1] != width or b.shape != (w.shape[0],):
                raise PolicyFileError(f"layer {i}: weights {w.shape} and bias {b.shape} do "
                                      f"not take {width} inputs")
            width = w.shape[0]
        if width != self.low.shape[0]:
            raise PolicyFileError(f"the network gives {width} actions, the bounds "
                                  f"{self.low.shape[0]}")
        self.n_obs, self.n_actions = self.mean.shape[0], width

    @classmethod
    def load(cls, path: str | Path) -> NumpyPolicy:
        """Read a ``.npz`` of ``python -m agents.export --format numpy``.

        Raises
        ------
        PolicyFileError
            No such file, not an ``.npz``, or not of agents.export.
        """
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError) as exc:
            raise PolicyFileError(f"cannot read the policy {path}: {exc}") from None
        return cls(arrays)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions (n, A) float32 for raw observations (n, O)."""
        z = np.clip((np.asarray(obs, dtype=np.float32) - self.mean) / self.std,
                    -self.clip_obs, self.clip_obs)
        h = z.astype(np.float32)
        for w, b, act, slope in self.layers:
            h = _activate(h @ w.T + b, act, slope)
        if self.output == "clip":
            return np.clip(h, self.low, self.high)
        if self.output == "tanh_rescale":
            h = np.tanh(h)
        return self.low + (np.float32(0.5) * (h + np.float32(1.0)) * (self.high - self.low))


class OnnxPolicy:
    """An exported ``.onnx`` policy run by onnxruntime (CPU, one thread: one decision at
    batch 1 gains nothing from more and a rig's loop should not compete for cores).

    Parameters
    ----------
    path : str or Path

    Raises
    ------
    PolicyFileError
        onnxruntime is not installed (``pip install -e '.[export]'``), or the file is
        missing or not a model it can run.
    """

    def __init__(self, path: str | Path) -> None:
        try:
            import onnxruntime as ort
        except ImportError:
            raise PolicyFileError("running an .onnx policy needs onnxruntime: "
                                  "pip install -e '.[export]'") from None
        options = ort.SessionOptions()
        options.intra_op_num_threads = 1
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        try:
            self.session = ort.InferenceSession(str(path), options,
                                                providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own classes, not OSError
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise PolicyFileError(f"cannot load the policy {path}: {first}") from None
        self.input_name = self.session.get_inputs()[0].name
        self.output_name = self.session.get_outputs()[0].name
        self.n_obs = int(self.session.get_inputs()[0].shape[1])

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions (n, A) float32 for raw observations (n, O)."""
        feed = {self.input_name: np.asarray(obs, dtype=np.float32).reshape(-1, self.n_obs)}
        return self.session.run([self.output_name], feed)[0]


def load_policy(path: str | Path) -> NumpyPolicy | OnnxPolicy:
    """The policy of an ``.onnx`` or ``.npz`` file of :mod:`agents.export`.

    Raises
    ------
    PolicyFileError
        Another suffix, or see :class:`NumpyPolicy` / :class:`OnnxPolicy`.
    """
    path = Path(path)
    if not path.is_file():
        raise PolicyFileError(f"no policy file {path}")
    if path.suffix == ".onnx":
        return OnnxPolicy(path)
    if path.suffix == ".npz":
        return NumpyPolicy.load(path)
    raise PolicyFileError(f"{path}: a policy is an .onnx or .npz file of agents.export")


__all__ = ["NumpyPolicy", "OnnxPolicy", "PolicyFileError", "load_policy"]
