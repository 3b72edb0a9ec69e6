"""The per-tick kernels compile without numba's reference counting (docs/decisions.md,
"No reference counting in the kernels"): with it, the atomic increments and decrements
around inlined helpers took most of a closed-loop evaluation's time. The speed itself is
measured by ``make bench``; this guards the flag, whose removal would fail no other test
(the results are bit-identical either way)."""

from __future__ import annotations

import pytest

from pneuma_gym import cost, rollout_kernel
from pneuma_gym.controllers import kernel as controller_kernel
from pneuma_gym.plant import dynamics, integrator, openloop, spool

TICK_KERNELS = {
    "integrator.advance_tick": integrator.advance_tick,
    "integrator.physics_step": integrator.physics_step,
    "integrator.rk_step": integrator.rk_step,
    "dynamics.refine_event": dynamics.refine_event,
    "dynamics.apply_event": dynamics.apply_event,
    "dynamics.settle_held_leg": dynamics.settle_held_leg,
    "spool.transition": spool.transition,
    "controllers.controller_step": controller_kernel.controller_step,
    "cost.accumulate": cost.accumulate,
    "rollout_kernel._closed_loop_ticks": rollout_kernel._closed_loop_ticks,
    "openloop._run_ticks": openloop._run_ticks,
}


@pytest.mark.parametrize("name", list(TICK_KERNELS))
def test_tick_kernels_compile_without_reference_counting(name: str) -> None:
    assert TICK_KERNELS[name].targetoptions.get("_nrt") is False, name


def test_allocating_wrappers_keep_the_runtime() -> None:
    """The wrappers that allocate the scratch must keep NRT (else they cannot compile)."""
    for fn in (rollout_kernel.closed_loop, openloop._run_one, integrator.make_workspace):
        assert fn.targetoptions.get("_nrt", True) is True

