"""Tests of pneuma_gym.controllers.gains (layouts, bounds, normalised map, JSON)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pneuma_gym.controllers import kernel as controller_kernel
from pneuma_gym.controllers.config import pack_controller
from pneuma_gym.controllers.gains import GainLayout, GainSet, layout_for
from pneuma_gym.errors import ParameterError

LAYOUTS = [("pid", "shared"), ("pid", "per-loop"), ("cooperative", "shared"),
           ("cooperative", "per-loop")]


# ----------------------------------------------------------------- layouts


@pytest.mark.parametrize(("controller", "layout", "size"), [
    ("pid", "shared", 3), ("pid", "per-loop", 9),
    ("cooperative", "shared", 4), ("cooperative", "per-loop", 12),
])
def test_layout_sizes(controller: str, layout: str, size: int) -> None:
    gl = layout_for(controller, layout)
    assert gl.size == size
    assert len(gl.names) == size == len(set(gl.names))
    assert gl.lower.shape == gl.upper.shape == (size,)
    assert np.all(gl.lower > 0) and np.all(gl.upper > gl.lower)


def test_layout_names() -> None:
    assert layout_for("pid").names == ("Kp", "Ki", "Kd")
    assert layout_for("pid", "per-loop").names == (
        "Kp1", "Kp2", "Kp3", "Ki1", "Ki2", "Ki3", "Kd1", "Kd2", "Kd3")
    assert layout_for("cooperative").names == ("Kp_a", "Ki_a", "Kp_d", "Ki_d")
    assert layout_for("cooperative", "per-loop").names == (
        "Kp_a_A", "Ki_a_A", "Kp_d_A", "Ki_d_A",
        "Kp_a_B", "Ki_a_B", "Kp_d_B", "Ki_d_B",
        "Kp_a_C", "Ki_a_C", "Kp_d_C", "Ki_d_C")
    units = {g.name: g.unit for g in layout_for("pid").specs}
    assert units == {"Kp": "1/m", "Ki": "1/(m s)", "Kd": "s/m"}


def test_unknown_controller_or_layout_suggests() -> None:
    with pytest.raises(ParameterError, match=r"did you mean 'cooperative'"):
        GainLayout("cooperativ", "shared")
    with pytest.raises(ParameterError, match=r"did you mean 'per-loop'"):
        GainLayout("pid", "perloop")


# ----------------------------------------------------------------- normalised map


@pytest.mark.parametrize(("controller", "layout"), LAYOUTS)
def test_normalized_map_is_inverse(controller: str, layout: str) -> None:
    gl = layout_for(controller, layout)
    rng = np.random.default_rng(1234)
    # log-uniform physical gains inside the bounds, as a batch (M, size)
    u = rng.uniform(size=(50, gl.size))
    phys = np.exp(np.log(gl.lower) + u * (np.log(gl.upper) - np.log(gl.lower)))
    z = gl.to_normalized(phys)
    assert z.shape == phys.shape
    assert np.all(z >= -1.0) and np.all(z <= 1.0)
    np.testing.assert_allclose(gl.from_normalized(z), phys, rtol=1e-12)
    # and the other way round
    z2 = rng.uniform(-1.0, 1.0, size=(50, gl.size))
    np.testing.assert_allclose(gl.to_normalized(gl.from_normalized(z2)), z2, atol=1e-12)


@pytest.mark.parametrize(("controller", "layout"), LAYOUTS)
def test_bounds_map_to_minus_one_and_one(controller: str, layout: str) -> None:
    gl = layout_for(controller, layout)
    np.testing.assert_allclose(gl.to_normalized(gl.lower), -np.ones(gl.size), atol=1e-12)
    np.testing.assert_allclose(gl.to_normalized(gl.upper), np.ones(gl.size), atol=1e-12)
    np.testing.assert_allclose(gl.from_normalized(-np.ones(gl.size)), gl.lower, rtol=1e-12)
    np.testing.assert_allclose(gl.from_normalized(np.ones(gl.size)), gl.upper, rtol=1e-12)
    # the centre is the geometric mean (log scale)
    np.testing.assert_allclose(gl.from_normalized(np.zeros(gl.size)),
                               np.sqrt(gl.lower * gl.upper), rtol=1e-12)


def test_out_of_range_normalized_clips() -> None:
    gl = layout_for("pid")
    np.testing.assert_allclose(gl.from_normalized([5.0, -3.0, 1.5]),
                               [gl.upper[0], gl.lower[1], gl.upper[2]], rtol=1e-12)
    # physical gains outside the bounds clip too (documented): 0 -> lower bound -> -1
    np.testing.assert_allclose(gl.to_normalized([0.0, 1e9, gl.upper[2]]), [-1.0, 1.0, 1.0])


def test_from_normalized_rejects_bad_input() -> None:
    gl = layout_for("cooperative")
    with pytest.raises(ParameterError, match="4 values"):
        gl.from_normalized([0.0, 0.0, 0.0])
    with pytest.raises(ParameterError, match="finite"):
        gl.from_normalized([0.0, np.nan, 0.0, 0.0])


# ----------------------------------------------------------------- validation


@pytest.mark.parametrize(("values", "name"), [
    ((40.0, np.nan, 0.3), "Ki"),
    ((40.0, 20.0, -0.3), "Kd"),
    ((np.inf, 20.0, 0.3), "Kp"),
])
def test_bad_gain_value_names_the_gain(values: tuple[float, ...], name: str) -> None:
    with pytest.raises(ParameterError, match=rf"gain {name} = "):
        GainSet("pid", "shared", values)
    with pytest.raises(ParameterError, match=rf"gain {name} = "):
        layout_for("pid").to_normalized(values)


def test_bad_gain_value_in_per_loop_and_batch() -> None:
    vals = [40.0, 20.0, 0.3, 10.0] * 3
    vals[6] = -1.0  # Kp_d of pair B
    with pytest.raises(ParameterError, match=r"gain Kp_d_B = -1"):
        GainSet("cooperative", "per-loop", tuple(vals))
    batch = np.ones((4, 3))
    batch[2, 1] = np.nan
    with pytest.raises(ParameterError, match=r"gain Ki = nan"):
        layout_for("pid").check(batch)


@pytest.mark.parametrize("values", [(1.0, 2.0), (1.0, 2.0, 3.0, 4.0), 5.0, np.ones((2, 2, 3))])
def test_wrong_shape_raises_with_names(values) -> None:
    with pytest.raises(ParameterError, match=r"need 3 values \(Kp, Ki, Kd\)"):
        layout_for("pid").check(values)


# ----------------------------------------------------------------- GainSet, JSON


def test_gainset_json_round_trip(tmp_path) -> None:
    gs = GainSet("cooperative", "per-loop", tuple(float(i + 1) for i in range(12)))
    path = tmp_path / "gains.json"
    gs.save(path)
    data = json.loads(path.read_text())
    assert data["controller"] == "cooperative" and data["layout"] == "per-loop"
    assert data["gains"]["Ki_d_C"] == 12.0 and data["gains"]["Kp_a_A"] == 1.0
    assert data["units"]["Kp_a_B"] == "1/m" and data["units"]["Ki_d_C"] == "1/(m s)"
    assert set(data["units"]) == set(gs.gain_layout.names)
    back = GainSet.load(path)
    assert back == gs
    assert back.values == gs.values


def test_gainset_coerces_values_to_float_tuple() -> None:
    gs = GainSet("pid", "shared", np.array([40, 20, 1]))
    assert gs.values == (40.0, 20.0, 1.0)
    assert all(type(v) is float for v in gs.values)
    assert gs.as_dict() == {"Kp": 40.0, "Ki": 20.0, "Kd": 1.0}


def test_gainset_load_errors(tmp_path) -> None:
    with pytest.raises(ParameterError, match="does not exist"):
        GainSet.load(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ParameterError, match="not valid JSON"):
        GainSet.load(bad)
    nokeys = tmp_path / "nokeys.json"
    nokeys.write_text(json.dumps({"controller": "pid", "gains": {"Kp": 1}}))
    with pytest.raises(ParameterError, match="needs keys 'controller', 'layout' and 'gains'"):
        GainSet.load(nokeys)


def test_from_dict_unknown_and_missing_names() -> None:
    with pytest.raises(ParameterError, match=r"'Kpp'.*did you mean 'Kp'.*Kd, Ki, Kp"):
        GainSet.from_dict("pid", "shared", {"Kpp": 1.0, "Ki": 1.0, "Kd": 1.0})
    with pytest.raises(ParameterError, match=r"missing \['Kd'\]"):
        GainSet.from_dict("pid", "shared", {"Kp": 1.0, "Ki": 1.0})
    gs = GainSet.from_dict("cooperative", "shared",
                           {"Ki_d": 4.0, "Kp_d": 3.0, "Ki_a": 2.0, "Kp_a": 1.0})
    assert gs.values == (1.0, 2.0, 3.0, 4.0)  # layout order, not dict order


# ----------------------------------------------------------------- layout conversion


@pytest.mark.parametrize(("controller", "values"), [
    ("pid", (40.0, 20.0, 0.3)),
    ("cooperative", (40.0, 20.0, 60.0, 10.0)),
])
def test_with_layout_round_trip(controller: str, values: tuple[float, ...]) -> None:
    shared = GainSet(controller, "shared", values)
    per = shared.with_layout("per-loop")
    assert per.layout == "per-loop" and per.controller == controller
    d = per.as_dict()
    for name, v in shared.as_dict().items():
        loops = ("1", "2", "3") if controller == "pid" else ("_A", "_B", "_C")
        assert [d[name + s] for s in loops] == [v, v, v]
    # the kernel sees the same gains either way
    np.testing.assert_array_equal(shared.gain_layout.expand(shared.values),
                                  per.gain_layout.expand(per.values))
    assert per.with_layout("shared") == shared
    assert shared.with_layout("shared") is shared


@pytest.mark.parametrize("controller", ["pid", "cooperative"])
def test_unequal_per_loop_cannot_be_shared(controller: str) -> None:
    gl = layout_for(controller, "per-loop")
    vals = np.sqrt(gl.lower * gl.upper)
    vals[-1] *= 2.0  # the last loop's last gain differs
    with pytest.raises(ParameterError, match="differ between loops"):
        GainSet(controller, "per-loop", tuple(vals)).with_layout("shared")


def test_with_layout_unknown_name_suggests() -> None:
    with pytest.raises(ParameterError, match="per-loop"):
        GainSet("pid", "shared", (40.0, 20.0, 0.3)).with_layout("perloop")


# ----------------------------------------------------------------- expand: where the kernel reads


def test_expand_pid_shared_puts_gains_where_the_kernel_reads() -> None:
    cfg = pack_controller(GainSet("pid", "shared", (1.0, 2.0, 3.0)), None, 1e-3)
    g = cfg[controller_kernel.K_GAINS:]
    np.testing.assert_array_equal(g[0:3], [1.0, 1.0, 1.0])   # Kp per cylinder
    np.testing.assert_array_equal(g[3:6], [2.0, 2.0, 2.0])   # Ki
    np.testing.assert_array_equal(g[6:9], [3.0, 3.0, 3.0])   # Kd
    np.testing.assert_array_equal(g[9:12], [0.0, 0.0, 0.0])
    assert cfg[controller_kernel.K_KIND] == controller_kernel.KIND_PID
    assert cfg[controller_kernel.K_DT] == 1e-3


def test_expand_pid_per_loop_order() -> None:
    vals = tuple(float(i + 1) for i in range(9))  # Kp1..3 = 1..3, Ki1..3 = 4..6, Kd = 7..9
    e = layout_for("pid", "per-loop").expand(vals)
    np.testing.assert_array_equal(e, [*vals, 0.0, 0.0, 0.0])
    # kernel layout: cylinder i reads Kp at i, Ki at 3 + i, Kd at 6 + i
    for i in range(3):
        assert (e[i], e[3 + i], e[6 + i]) == (1.0 + i, 4.0 + i, 7.0 + i)


def test_expand_cooperative_orders() -> None:
    shared = layout_for("cooperative").expand((1.0, 2.0, 3.0, 4.0))
    np.testing.assert_array_equal(shared, [1, 2, 3, 4] * 3)
    vals = tuple(float(i + 1) for i in range(12))
    per = layout_for("cooperative", "per-loop").expand(vals)
    # kernel: pair p reads Kp_a, Ki_a, Kp_d, Ki_d at 4 p + 0..3
    gl = layout_for("cooperative", "per-loop")
    for p, pn in enumerate("ABC"):
        for k, base in enumerate(("Kp_a", "Ki_a", "Kp_d", "Ki_d")):
            assert per[4 * p + k] == vals[gl.names.index(f"{base}_{pn}")]


def test_expand_batch_shape() -> None:
    batch = np.arange(1, 13, dtype=float).reshape(4, 3)
    out = layout_for("pid").expand(batch)
    assert out.shape == (4, 12)
    np.testing.assert_array_equal(out[2, :9], np.repeat(batch[2], 3))
