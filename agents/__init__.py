"""Stable-baselines3 training and evaluation for the PneumaGym environments.

The only place where torch is imported. Install with ``pip install -e ".[rl]"``.
:mod:`agents.oracle` (hindsight bounds on what a gain scheduler can win) needs only the
default install (gymnasium, ``cma``).
"""
