"""Stable-baselines3 training and evaluation for the PneumaGym environments.

The only place where torch is imported. Install with ``pip install -e ".[rl]"``.
"""
