"""Speed of an exported policy: one decision at batch 1 on one core. Run with ``make
bench``; prints, as its last lines::

    policy_us=<onnxruntime, PPO on ValveControl-v0, us per decision>
    policy_us_numpy=<the plain-numpy forward pass, us per decision>

The policies are the packaged networks of ValveControl-v0 (``agents/hyperparams``): PPO
(42 observations, 64-64 tanh, 3 actions) and SAC (256-256 ReLU), untrained (speed does
not depend on the weights), with VecNormalize statistics of a few hundred steps folded
in. Each figure is the best of 7 repeats of the mean over 2000 calls on one recorded
observation; onnxruntime runs with ``intra_op_num_threads=1``, torch with one thread.
The baseline, in the same process: SB3's ``model.predict(vecnormalize.normalize_obs(obs),
deterministic=True)`` as ``agents.evaluate`` calls it.
"""

from __future__ import annotations

import agents  # noqa: F401  (first: OMP_WAIT_POLICY before torch and numba load)

# isort: split
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from stable_baselines3.common.vec_env import VecNormalize

from agents.deploy import NumpyPolicy, OnnxPolicy
from agents.export import numpy_arrays, write_onnx
from agents.sb3_vec import make_sb3_vec_env
from agents.train import TrainSpec, resolve_spec

ENV = "PneumaGym/ValveControl-v0"
CALLS, REPEATS = 2000, 7


def per_call_us(fn: Callable[[], object], calls: int = CALLS, repeats: int = REPEATS) -> float:
    """Best over ``repeats`` of the mean wall time of ``calls`` calls, us."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t0) / calls)
    return best * 1e6


def measure(algo: str) -> tuple[float, float, float, str]:
    """(onnx us, numpy us, SB3 us, network) for the packaged ``algo`` network."""
    _, r = resolve_spec(TrainSpec(env_id=ENV, algo=algo, eval_suite=None))
    venv = VecNormalize(make_sb3_vec_env(ENV, n_envs=2, seed=0, **r.env_kwargs),
                        **r.normalize_kwargs)
    kw = {k: v for k, v in r.model_kwargs.items() if k in ("policy_kwargs",)}
    import stable_baselines3 as sb3

    model = getattr(sb3, algo.upper())(r.policy, venv, seed=0, device="cpu", **kw)
    venv.reset()
    for _ in range(200):  # statistics of real observations
        venv.step(np.zeros((2, 3), np.float32))
    stats = venv
    stats.training = False
    raw = venv.get_original_obs()[:1].astype(np.float32)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "policy.onnx"
        write_onnx(model, stats, path)
        onnx = OnnxPolicy(path)
    plain = NumpyPolicy(numpy_arrays(model, stats))
    expected = model.predict(stats.normalize_obs(raw), deterministic=True)[0]
    assert np.allclose(onnx(raw), expected, atol=1e-5)
    assert np.allclose(plain(raw), expected, atol=1e-5)
    t_onnx = per_call_us(lambda: onnx(raw))
    t_numpy = per_call_us(lambda: plain(raw))
    t_sb3 = per_call_us(lambda: model.predict(stats.normalize_obs(raw), deterministic=True),
                        calls=CALLS // 4)
    arrays = numpy_arrays(model, stats)
    widths = [int(arrays["w0"].shape[1])] + [int(arrays[f"w{i}"].shape[0])
                                             for i in range(int(arrays["n_layers"]))]
    net = "-".join(map(str, widths)) + f" {arrays['act0']}"
    venv.close()
    return t_onnx, t_numpy, t_sb3, net


def main() -> None:
    import torch

    torch.set_num_threads(1)
    print(f"exported policies of {ENV}, one decision at batch 1, one thread, best of "
          f"{REPEATS} x {CALLS} calls (SB3 {CALLS // 4})")
    figures = {}
    for algo in ("ppo", "sac"):
        t_onnx, t_numpy, t_sb3, net = measure(algo)
        figures[algo] = (t_onnx, t_numpy)
        print(f"{algo} ({net}): onnxruntime {t_onnx:.1f} us, numpy {t_numpy:.1f} us, "
              f"SB3 predict {t_sb3:.1f} us (baseline): SB3/onnxruntime = "
              f"{t_sb3 / t_onnx:.1f}x, SB3/numpy = {t_sb3 / t_numpy:.1f}x")
    print(f"policy_us={figures['ppo'][0]:.1f}")
    print(f"policy_us_numpy={figures['ppo'][1]:.1f}")


if __name__ == "__main__":
    main()
