"""Tests of pneuma_gym.params: presets, TOML round trip, validation, derived quantities.

Also the timing checks that are parameter validation in spirit: ``Solver`` step sizes and
``Sensors.position_rate`` against the control rate (checked when the plant is packed).
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from pneuma_gym.errors import ParameterError
from pneuma_gym.params import (
    DEFAULT_PRESET,
    PRESETS,
    Branch,
    Cylinder,
    Friction,
    Gas,
    PlantParams,
    Plate,
    Supply,
    Valve,
    from_dict,
    load,
    preset,
    resolve,
    save,
    to_dict,
)
from pneuma_gym.plant import Solver, pack, simulate_open_loop
from pneuma_gym.plant import layout as plant_layout

#: What the paper-rig preset documents (params.py module docstring), per branch.
PAPER_RIG_SCATTER = {
    "friction_scale": (1.00, 1.25, 0.80),
    "viscous_scale": (1.00, 1.15, 0.90),
    "null_offset": (0.010, -0.015, 0.005),
    "dead_volume_scale": (1.00, 1.30, 0.85),
}


# ----------------------------------------------------------------- presets


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_construct(name: str) -> None:
    p = preset(name)
    assert isinstance(p, PlantParams)
    assert len(p.branches) == 3
    assert resolve(name) == p
    # the default constructor is the ideal preset
    if name == "ideal":
        assert p == PlantParams()
        assert all(b == Branch() for b in p.branches)


def test_paper_rig_branches_differ_as_documented() -> None:
    ideal, rig = preset("ideal"), preset("paper-rig")
    for key, values in PAPER_RIG_SCATTER.items():
        assert tuple(getattr(b, key) for b in rig.branches) == values
    # everything else is the nominal plant
    for b in rig.branches:
        assert b.valve_area_scale == 1.0
        assert b.payload == 0.0
    for section in ("gas", "supply", "valve", "cylinder", "friction", "sensors", "geometry",
                    "plate"):
        assert getattr(rig, section) == getattr(ideal, section)


def test_paper_rig_scatter_reaches_the_packed_plant() -> None:
    """The per-branch scales multiply the nominal values in the arrays the kernels read."""
    rig = preset("paper-rig")
    cp = pack(rig).cyl
    fr, cyl = rig.friction, rig.cylinder
    scale = np.array(PAPER_RIG_SCATTER["friction_scale"])
    np.testing.assert_allclose(cp[:, plant_layout.C_COULOMB], fr.coulomb * scale, rtol=1e-15)
    np.testing.assert_allclose(cp[:, plant_layout.C_STATIC], fr.static * scale, rtol=1e-15)
    np.testing.assert_allclose(cp[:, plant_layout.C_VISCOUS],
                               fr.viscous * np.array(PAPER_RIG_SCATTER["viscous_scale"]),
                               rtol=1e-15)
    np.testing.assert_allclose(cp[:, plant_layout.C_NULL_OFFSET], PAPER_RIG_SCATTER["null_offset"],
                               rtol=0)
    dv = np.array(PAPER_RIG_SCATTER["dead_volume_scale"])
    np.testing.assert_allclose(cp[:, plant_layout.C_V0_CAP], cyl.dead_volume_cap * dv, rtol=1e-15)
    np.testing.assert_allclose(cp[:, plant_layout.C_V0_ROD], cyl.dead_volume_rod * dv, rtol=1e-15)


def test_unknown_preset_suggests() -> None:
    with pytest.raises(ParameterError, match=r"'paper_rig'.*did you mean 'paper-rig'"):
        preset("paper_rig")


# ----------------------------------------------------------------- TOML


@pytest.mark.parametrize(
    "params",
    [
        preset("ideal"),
        preset("paper-rig"),
        preset("paper-rig").replace(
            valve={"flow_model": "iso6358", "iso_critical_ratio": 0.25},
            plate={"enabled": True, "mass": 2.0},
            supply={"line_volume": 2e-4},
        ),
    ],
    ids=["ideal", "paper-rig", "modified"],
)
def test_toml_round_trip(params: PlantParams, tmp_path: Path) -> None:
    path = tmp_path / "plant.toml"
    save(params, path)
    back = load(path)
    assert back == params
    assert to_dict(back) == to_dict(params)
    # and the dict form round-trips on its own
    assert from_dict(to_dict(params)) == params


def test_load_preset_with_partial_override(tmp_path: Path) -> None:
    """``preset = "paper-rig"`` is the base; the tables override only the keys they name."""
    path = tmp_path / "rig.toml"
    path.write_text(
        'preset = "paper-rig"\n'
        "[friction]\n"
        "coulomb = 25.0\n"
        "static = 35.0\n"
        "[supply]\n"
        "pressure = 6.0e5\n"
        "[[branches]]\n"
        "payload = 1.0\n"
        "[[branches]]\n"
        "payload = 2.0\n"
        "[[branches]]\n"
        "null_offset = 0.0\n"
    )
    p = load(path)
    rig = preset("paper-rig")
    assert p.friction == dataclasses.replace(rig.friction, coulomb=25.0, static=35.0)
    assert p.supply == dataclasses.replace(rig.supply, pressure=6.0e5)
    assert p.cylinder == rig.cylinder and p.valve == rig.valve
    assert [b.payload for b in p.branches] == [1.0, 2.0, 0.0]
    # the branch tables are merged with the preset's, not replacing them
    assert [b.friction_scale for b in p.branches] == list(PAPER_RIG_SCATTER["friction_scale"])
    assert [b.null_offset for b in p.branches] == [0.010, -0.015, 0.0]


def test_a_partial_file_overlays_the_default_plant_or_its_base(tmp_path: Path) -> None:
    """Without a base a file changes the default plant (paper-rig) in its own fields
    only; ``base = "ideal"`` (or the older ``preset``) starts from that preset instead."""
    path = tmp_path / "p.toml"
    path.write_text("[cylinder]\npiston_mass = 0.5\n")
    assert DEFAULT_PRESET == "paper-rig"
    assert load(path) == preset("paper-rig").replace(cylinder={"piston_mass": 0.5})
    assert resolve(str(path)) == load(path)
    for key in ("base", "preset"):
        path.write_text(f'{key} = "ideal"\n[cylinder]\npiston_mass = 0.5\n')
        assert load(path) == preset("ideal").replace(cylinder={"piston_mass": 0.5})
    path.write_text('base = "ideal"\n')  # a preset by file: not empty
    assert load(path) == preset("ideal")


@pytest.mark.parametrize(("text", "match"), [
    ("", r"plant file '.*p\.toml' is empty: give the tables to change \(they overlay the "
         r"'paper-rig' preset\) or base = \"<preset>\" \(ideal, paper-rig\)"),
    ("# only a comment\n\n", "is empty"),
    ('base = "paper-rgi"\n', r"base = 'paper-rgi' in plant file '.*' must be a preset name, "
                              r"one of ideal, paper-rig \(did you mean 'paper-rig'\?\)"),
    ("base = 3\n", r"base = 3 in plant file .* one of ideal, paper-rig"),
    ('base = "ideal"\npreset = "ideal"\n', "gives both 'base' and 'preset'"),
    ('controller = "pid"\nlayout = "shared"\n[gains]\nKp = 40.0\n',
     r"plant '.*p\.toml' is a gains file \(best_gains\.json format\); a plant is a preset "
     r"name \(ideal, paper-rig\) or a plant TOML file"),
], ids=["empty", "comment", "unknown-base", "base-not-a-name", "base-and-preset",
        "exported-gains"])
def test_plant_files_that_are_no_plant_are_refused(text: str, match: str,
                                                   tmp_path: Path) -> None:
    path = tmp_path / "p.toml"
    path.write_text(text)
    with pytest.raises(ParameterError, match=match):
        load(path)


def test_a_plant_argument_that_is_a_path_is_named_as_one(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    """A path-looking plant that is no plant TOML says what it is (no such file, a
    folder, a gains file, another file), not "unknown plant preset"."""
    from pneuma_gym.controllers.defaults import hand_tuned

    monkeypatch.chdir(tmp_path)
    hand_tuned("pid").save(tmp_path / "best_gains.json")
    (tmp_path / "notes.txt").write_text("[friction]\ncoulomb = 1.0\n")
    (tmp_path / "rigs").mkdir()
    kinds = " or a plant TOML file"
    for arg, says in (("best_gains.json", "'best_gains.json' is a gains file (best_gains.json "
                                         "format); a plant is a preset name (ideal, paper-rig)"),
                      ("gains.json", "plant 'gains.json': no such file; a plant is a preset"),
                      ("runs/x/fitted_plant", "plant 'runs/x/fitted_plant': no such file"),
                      ("rigs", "plant 'rigs' is a folder"),
                      ("notes.txt", "plant 'notes.txt' is not a plant TOML file (its name "
                                    "does not end in .toml)"),
                      ("missing.toml", "plant file 'missing.toml' does not exist")):
        with pytest.raises(ParameterError) as exc:
            resolve(arg)
        assert says in str(exc.value), (arg, str(exc.value))
        assert "unknown plant preset" not in str(exc.value)
        assert arg.endswith(".toml") or kinds in str(exc.value)
    with pytest.raises(ParameterError, match="unknown plant preset 'paper-rgi' "
                                             r"\(did you mean 'paper-rig'\?\)"):
        resolve("paper-rgi")


def test_saved_and_fitted_plants_load_as_the_same_plant(tmp_path: Path) -> None:
    """A file written by save (so fitted_plant.toml of pneuma-tune fit) holds every field,
    so it loads as the plant it was written from whatever the default base is: a plant on
    the ideal base included, and the fit's own writer."""
    from pneuma_gym.fitting.parameters import parameter_space
    from tuning.fit import fitted_plant

    plant = preset("ideal").replace(branches=[{"null_offset": 0.02}, {}, {"payload": 1.5}],
                                    friction={"coulomb": 12.5})
    path = tmp_path / "plant.toml"
    save(plant, path)
    assert load(path) == plant
    assert set(tomllib.loads(path.read_text())) == {*to_dict(plant)}
    space = parameter_space(plant, ["branches[*].null_offset"], None)
    fitted = fitted_plant(space, np.array([0.001, -0.002, 0.003]))
    save(fitted, tmp_path / "fitted_plant.toml")
    back = load(tmp_path / "fitted_plant.toml")
    assert back == fitted and back.branches[2].payload == 1.5
    assert back.friction.coulomb == 12.5


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("[frction]\ncoulomb = 1.0\n", r"'frction'.*did you mean 'friction'"),
        ("[friction]\ncolomb = 1.0\n", r"'colomb'.*did you mean 'coulomb'"),
        ("[cylinder]\nstrok = 0.1\n", r"\[cylinder\].*'strok'.*did you mean 'stroke'"),
        ('preset = "paper-rgi"\n', r"'paper-rgi'.*did you mean 'paper-rig'"),
    ],
    ids=["section", "key", "key-names-section", "preset"],
)
def test_load_unknown_names_suggest(text: str, pattern: str, tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ParameterError, match=pattern):
        load(path)


def test_replace_unknown_names_suggest() -> None:
    p = preset("ideal")
    with pytest.raises(ParameterError, match=r"'frictoin'.*did you mean 'friction'"):
        p.replace(frictoin={"coulomb": 1.0})
    with pytest.raises(ParameterError, match=r"'viscus'.*did you mean 'viscous'"):
        p.replace(friction={"viscus": 1.0})


def test_load_missing_and_malformed_files(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="does not exist"):
        load(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[friction\n")
    with pytest.raises(ParameterError, match="not valid TOML"):
        load(bad)


def test_replace_partial_branches_keeps_the_preset_scatter() -> None:
    p = preset("paper-rig").replace(branches=[{"payload": 1.0}] * 3)
    assert [b.payload for b in p.branches] == [1.0, 1.0, 1.0]
    assert [b.friction_scale for b in p.branches] == list(PAPER_RIG_SCATTER["friction_scale"])


# ----------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("build", "field", "rng"),
    [
        (lambda: Cylinder(piston_mass=-0.4), "Cylinder.piston_mass", r"\[0.001, 1000.0\] kg"),
        (lambda: Branch(payload=-1.0), "Branch.payload", r"\[0.0, 10000.0\] kg"),
        (lambda: Plate(mass=-1.5), "Plate.mass", r"\[0.0, 10000.0\] kg"),
        (lambda: Supply(pressure=9.0e4), "Supply.pressure", r"\[120000.0, 2000000.0\] Pa"),
        (lambda: Cylinder(stroke=0.0), "Cylinder.stroke", r"\[0.001, 5.0\] m"),
        (lambda: Cylinder(stroke=-0.1), "Cylinder.stroke", r"\[0.001, 5.0\] m"),
        (lambda: Friction(coulomb=math.nan), "Friction.coulomb", r"\[0.0, 100000.0\] N"),
        (lambda: Gas(temperature=math.inf), "Gas.temperature", r"\[150.0, 500.0\] K"),
        (lambda: Valve(effective_area=-1e-6), "Valve.effective_area", r"\[0.0, 0.001\] m\^2"),
    ],
    ids=["negative-mass", "negative-payload", "negative-plate-mass", "supply-below-atm",
         "zero-stroke", "negative-stroke", "nan", "inf", "negative-area"],
)
def test_out_of_range_values_name_field_and_range(build: Callable[[], object], field: str,
                                                    rng: str) -> None:
    with pytest.raises(ParameterError, match=re.escape(field) + r" = .* outside its valid "
                       r"range " + rng):
        build()


def test_parameter_error_is_a_value_error() -> None:
    with pytest.raises(ValueError):
        Cylinder(piston_mass=-1.0)


def test_supply_must_exceed_atmospheric() -> None:
    """Both within their own ranges, but the supply is not above the atmosphere."""
    with pytest.raises(ParameterError, match=r"Supply.pressure = .* must exceed "
                       r"Supply.atmospheric_pressure"):
        Supply(pressure=1.2e5, atmospheric_pressure=1.2e5)


@pytest.mark.parametrize("rod", [0.040, 0.050])
def test_rod_must_be_thinner_than_bore(rod: float) -> None:
    with pytest.raises(ParameterError, match=r"Cylinder.rod_diameter = .* must be smaller "
                       r"than Cylinder.bore = 0.04"):
        Cylinder(rod_diameter=rod)


def test_static_friction_not_below_coulomb() -> None:
    with pytest.raises(ParameterError, match=r"Friction.static = 20.0 N must be >= "
                       r"Friction.coulomb = 30.0 N"):
        Friction(static=20.0)
    # also through replace / from_dict
    with pytest.raises(ParameterError, match=r"Friction\.static"):
        preset("ideal").replace(friction={"coulomb": 50.0})


def test_non_numbers_are_rejected() -> None:
    with pytest.raises(ParameterError, match=r"Cylinder\.bore must be a number"):
        Cylinder(bore="40 mm")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=r"Gas\.temperature must be a number"):
        Gas(temperature=True)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=r"flow_model 'sanvile'.*did you mean 'sanville'"):
        Valve(flow_model="sanvile")
    with pytest.raises(ParameterError, match="three Branch objects"):
        PlantParams(branches=(Branch(), Branch()))  # type: ignore[arg-type]


def test_integers_are_stored_as_floats() -> None:
    c = Cylinder(piston_mass=1)
    assert isinstance(c.piston_mass, float) and c.piston_mass == 1.0


# ----------------------------------------------------------------- derived quantities


def test_derived_areas() -> None:
    c = Cylinder()
    assert c.area_cap == pytest.approx(1.2566e-3, rel=1e-4)
    assert c.area_rod_side == pytest.approx(1.0556e-3, rel=1e-4)
    assert c.area_cap - c.area_rod_side == pytest.approx(c.area_rod, rel=1e-12)
    assert c.half_stroke == 0.05
    assert Gas().critical_ratio == pytest.approx(0.5283, abs=1e-4)


def test_overriding_bore_updates_derived_areas() -> None:
    """Derived quantities are properties: they follow an override, nothing is stale."""
    p = preset("ideal").replace(cylinder={"bore": 0.050, "stroke": 0.2})
    assert p.cylinder.area_cap == pytest.approx(math.pi * 0.05**2 / 4, rel=1e-15)
    assert p.cylinder.area_rod_side == pytest.approx(math.pi * (0.05**2 - 0.016**2) / 4,
                                                     rel=1e-14)
    assert p.cylinder.half_stroke == 0.1
    cp = pack(p).cyl
    np.testing.assert_allclose(cp[:, plant_layout.C_AREA_CAP], p.cylinder.area_cap, rtol=1e-15)
    np.testing.assert_allclose(cp[:, plant_layout.C_AREA_ROD_SIDE], p.cylinder.area_rod_side,
                               rtol=1e-15)
    np.testing.assert_allclose(cp[:, plant_layout.C_HALF_STROKE], 0.1, rtol=1e-15)


def test_derived_quantities_are_not_stored_fields(tmp_path: Path) -> None:
    names = {f.name for f in dataclasses.fields(Cylinder)}
    assert not names & {"area_cap", "area_rod_side", "area_rod", "half_stroke"}
    assert "area_cap" not in to_dict(preset("ideal"))["cylinder"]
    assert "critical_ratio" not in to_dict(preset("ideal"))["gas"]
    path = tmp_path / "p.toml"
    path.write_text("[cylinder]\narea_cap = 1e-3\n")
    with pytest.raises(ParameterError, match="area_cap"):
        load(path)


def test_params_are_frozen() -> None:
    c = Cylinder()
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.bore = 0.05  # type: ignore[misc]


# ----------------------------------------------------------------- timing checks


def _suggested_step(message: str) -> float:
    m = re.search(r"e\.g\. ([0-9.eE+-]+) s", message)
    assert m, f"no suggested physics_dt in: {message}"
    return float(m.group(1))


@pytest.mark.parametrize(
    "dt",
    [
        4e-4,
        6e-4,
        2.2e-4,
        3e-4,
    ],
)
def test_solver_rejects_non_dividing_step_and_suggests_a_valid_one(dt: float) -> None:
    with pytest.raises(ParameterError, match=r"physics_dt = .* does not divide") as info:
        Solver(physics_dt=dt)
    suggested = _suggested_step(str(info.value))
    s = Solver(physics_dt=suggested)  # the suggestion, as printed, must be accepted
    assert s.substeps * s.physics_dt == pytest.approx(s.control_period, rel=1e-9)


def test_solver_accepts_dividing_steps_and_rejects_bad_ones() -> None:
    assert Solver().substeps * Solver().physics_dt == pytest.approx(1e-3, rel=1e-12)
    assert Solver(physics_dt=2.5e-4).substeps == 4
    assert Solver(control_period=0.02, physics_dt=0.02).substeps == 1
    with pytest.raises(ParameterError, match="must not exceed"):
        Solver(physics_dt=2e-3)
    with pytest.raises(ParameterError, match="positive time"):
        Solver(physics_dt=0.0)
    with pytest.raises(ParameterError, match="positive time"):
        Solver(control_period=math.nan)
    with pytest.raises(ParameterError, match="'rk5'"):
        Solver(method="rk5")


@pytest.mark.parametrize("rate", [300.0, 333.0, 700.0])
def test_position_rate_must_divide_control_rate(rate: float) -> None:
    p = preset("ideal").replace(sensors={"position_rate": rate})
    with pytest.raises(ParameterError, match=r"Sensors.position_rate = .* must divide the "
                       r"control rate 1000 Hz"):
        pack(p)
    with pytest.raises(ParameterError, match="position_rate"):
        simulate_open_loop(np.zeros((4, 3)), p)


def test_position_sensor_faster_than_the_loop_is_read_every_tick() -> None:
    """A sensor at least as fast as the control loop is read every tick (latest sample)."""
    for rate in (1000.0, 2000.0, 1500.0):
        g = pack(preset("ideal").replace(sensors={"position_rate": rate})).glob
        assert g[plant_layout.G_POS_DECIM] == 1.0


def test_position_rate_divisors_pack() -> None:
    for rate, decim in ((1000.0, 1), (500.0, 2), (250.0, 4), (100.0, 10)):
        g = pack(preset("ideal").replace(sensors={"position_rate": rate})).glob
        assert g[plant_layout.G_POS_DECIM] == decim
    g = pack(preset("ideal").replace(sensors={"position_rate": 50.0}), control_period=0.02).glob
    assert g[plant_layout.G_POS_DECIM] == 1
