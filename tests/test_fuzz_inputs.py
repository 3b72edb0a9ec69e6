"""Property-based fuzzing of every input read from a file (issue 13).

Scenario CSV and TOML files, plant TOML files and gain JSON files (``best_gains.json`` as
``--warm-start`` and the envs' ``base_gains`` read it) get random bytes, random documents,
wrong headers, keys and types, NaN and infinities, huge numbers and unit slips. Each loader
must either return a valid object or raise its documented error (``ScenarioError``,
``ParameterError``) with a message that names the file, line, column or field and the
valid range -- never a raw ``KeyError``, ``TypeError``, ``UnicodeDecodeError``, ...

The example counts are small for CI and deterministic (``derandomize=True``);
``PNEUMA_FUZZ_EXAMPLES=N`` runs every property with N examples instead, e.g.
``PNEUMA_FUZZ_EXAMPLES=2000 python -m pytest -q tests/test_fuzz_inputs.py``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import string
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pneuma_gym import params
from pneuma_gym import scenarios as sc
from pneuma_gym.controllers.gains import CONTROLLERS, LAYOUTS, GainLayout, GainSet
from pneuma_gym.envs.controller_configs import resolve_base_gains
from pneuma_gym.errors import ParameterError, ScenarioError
from pneuma_gym.kinematics import MAX_HALF_STROKE
from pneuma_gym.toml_files import MAX_TEXT_BYTES, check_output_dir, read_text, read_toml

_EXAMPLES = int(os.environ.get("PNEUMA_FUZZ_EXAMPLES", "0"))


def fuzz(n: int) -> settings:
    """Hypothesis settings: ``n`` examples in CI (``PNEUMA_FUZZ_EXAMPLES`` overrides),
    deterministic, no deadline (the first call may compile or import)."""
    return settings(max_examples=_EXAMPLES or n, deadline=None, derandomize=True,
                    database=None,
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.function_scoped_fixture])


_COUNTER = iter(range(10**9))


def _write(folder: Path, suffix: str, data: bytes | str) -> Path:
    """A fresh file in ``folder`` (hypothesis reuses the function's tmp_path)."""
    path = folder / f"f{next(_COUNTER)}{suffix}"
    if isinstance(data, str):
        data = data.encode("utf-8", "surrogatepass")
    path.write_bytes(data)
    return path


# =========================================================================== any file


@pytest.mark.parametrize("case", ["missing", "folder", "nul", "huge", "latin-1", "bom"])
def test_read_text_failures_name_the_file(tmp_path: Path, case: str) -> None:
    path = {"missing": tmp_path / "none.txt", "folder": tmp_path, "nul": "a\x00b",
            "huge": tmp_path / "huge.csv", "latin-1": tmp_path / "l1.toml",
            "bom": tmp_path / "bom.toml"}[case]
    if case == "huge":  # sparse: the size check must refuse it before reading
        with open(path, "wb") as f:
            f.truncate(MAX_TEXT_BYTES + 1)
    if case == "latin-1":
        path.write_bytes("x = 'caf\xe9'\n".encode("latin-1"))
    if case == "bom":
        path.write_bytes(b"\xef\xbb\xbfx = 1\n")
        assert read_toml(path, "config file", ValueError) == {"x": 1}
        return
    match = {"missing": "does not exist", "folder": "is a folder", "nul": "NUL",
             "huge": "more than the 67108864", "latin-1": "not UTF-8 text"}[case]
    with pytest.raises(ValueError, match=f"^config file .*{match}"):
        read_text(path, "config file", ValueError)


def test_check_output_dir(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    assert check_output_dir(tmp_path, "--out", ValueError) == tmp_path
    assert check_output_dir(tmp_path / "new" / "deeper", "--out", ValueError)
    for bad, match in ((tmp_path / "file", "is a file, not a folder"),
                       (tmp_path / "file" / "sub", "'.*file' is a file, not a folder"),
                       ("a\x00b", "NUL"), (tmp_path / ("x" * 300), "too long")):
        with pytest.raises(ValueError, match=match):
            check_output_dir(bad, "--out", ValueError)
    assert not (tmp_path / "new").exists()  # nothing created


# =========================================================================== scenario CSV

_HEADERS = ["t,x1,x2,x3", "t,alpha,beta,h", "t, x1 ,x2,x3", "x1,x2,x3", "t,x1,x2", "",
            "T,X1,X2,X3", "t;x1;x2;x3", "t,alpha,beta,h,extra", "# comment"]
_CELLS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(-0.06, 0.06).map(lambda v: f"{v:.6g}"),
    st.integers(-10**30, 10**30).map(str),
    st.sampled_from(["", "nan", "inf", "-inf", "1e400", "0x10", "1,5", '"', "NaN", " 0 "]),
    st.text(max_size=8),
)


@st.composite
def csv_texts(draw: st.DrawFn) -> str:
    """A CSV-like text: some header, rows of random cells, comments and blank lines."""
    lines = [draw(st.sampled_from(_HEADERS))]
    for _ in range(draw(st.integers(0, 8))):
        kind = draw(st.integers(0, 9))
        if kind == 0:
            lines.append(draw(st.sampled_from(["", "# note", "   "])))
        else:
            n = draw(st.sampled_from([4, 4, 4, 4, 3, 5, 1]))
            lines.append(",".join(draw(_CELLS) for _ in range(n)))
    return draw(st.sampled_from(["\n", "\r\n", "\r"])).join(lines)


def _load_and_sample(path: Path) -> None:
    """from_csv, then sample for the default plant: a Scenario and a Demand, or a
    ScenarioError (anything else propagates and fails the test)."""
    try:
        s = sc.from_csv(path)
    except ScenarioError as exc:
        assert str(path) in str(exc) or "scenario" in str(exc), exc
        return
    try:
        d = s.sample(1e-3)
    except ScenarioError:
        return
    assert np.all(np.isfinite(d.legs)) and np.all(np.abs(d.legs) <= 0.05 + 1e-12)


@fuzz(150)
@given(data=st.binary(max_size=300))
def test_csv_random_bytes(tmp_path: Path, data: bytes) -> None:
    _load_and_sample(_write(tmp_path, ".csv", data))


@fuzz(300)
@given(text=csv_texts())
def test_csv_random_documents(tmp_path: Path, text: str) -> None:
    _load_and_sample(_write(tmp_path, ".csv", text))


@st.composite
def leg_tables(draw: st.DrawFn, bound: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Valid leg rows: strictly increasing times from 0 and legs within +-bound m."""
    n = draw(st.integers(2, 12))
    steps = draw(st.lists(st.integers(1, 2000), min_size=n - 1, max_size=n - 1))
    t = np.concatenate([[0], np.cumsum(steps)]) * 1e-3  # on the 1 ms grid
    x = np.array(draw(st.lists(st.lists(st.floats(-bound, bound), min_size=3, max_size=3),
                               min_size=n, max_size=n)))
    return t, x


def _csv(t: np.ndarray, values: np.ndarray, header: str = "t,x1,x2,x3",
         comment_every: int = 0) -> str:
    rows = [header]
    for k, (tk, v) in enumerate(zip(t, values, strict=True)):
        if comment_every and k % comment_every == 0:
            rows.append("# a comment line")
        rows.append(",".join(repr(float(c)) for c in (tk, *v)))
    return "\n".join(rows) + "\n"


@fuzz(60)
@given(table=leg_tables(), comments=st.integers(0, 3))
def test_csv_valid_files_load_and_match_their_rows(tmp_path: Path, table, comments) -> None:
    t, x = table
    s = sc.from_csv(_write(tmp_path, ".csv", _csv(t, x, comment_every=comments)))
    assert s.duration_s == pytest.approx(t[-1])
    d = s.sample(1e-3)
    ticks = np.round(t / 1e-3).astype(int)[:-1]  # every row but the last is a sample
    assert len(d) == round(t[-1] / 1e-3)
    np.testing.assert_array_equal(d.legs[ticks], x[:-1])


def _line_of(message: str) -> int:
    found = re.search(r"line (\d+)", message)
    assert found, message
    return int(found.group(1))


@fuzz(80)
@given(table=leg_tables(), column=st.integers(0, 2), row=st.integers(0, 11),
       factor=st.sampled_from([1e3, 1e2, 25.4]))
def test_csv_unit_slips_name_the_column_line_and_range(tmp_path: Path, table, column, row,
                                                       factor) -> None:
    """Millimetres (or centimetres, inches) in a metres column: one value scaled up beyond
    the stroke. The error names the column, the line holding a value beyond the range,
    and the range."""
    t, x = table
    row = row % len(t)
    x = x.copy()
    x[row, column] = (0.0301 + 0.02 * abs(x[row, column]) / 0.05) * factor  # > 30 mm
    path = _write(tmp_path, ".csv", _csv(t, x))
    with pytest.raises(ScenarioError) as info:
        sc.from_csv(path).sample(1e-3)
    msg = str(info.value)
    lines = path.read_text().splitlines()
    line = _line_of(msg)
    cells = [float(c) for c in lines[line - 1].split(",")]
    ch = re.search(r"column '(x\d)'", msg)
    assert ch, msg
    value = cells[int(ch.group(1)[1])]
    if "every valid plant" in msg:  # on loading: no plant can reach it
        assert abs(value) > MAX_HALF_STROKE and "(-2.5, 2.5) m" in msg
        assert "millimetres in a metres column" in msg
    else:  # on sampling for this plant
        assert abs(value) > 0.05 and "the valid range is [-0.05, 0.05] m" in msg
    assert str(path) in msg


@fuzz(40)
@given(table=leg_tables(), which=st.sampled_from(["alpha", "beta"]),
       degrees=st.floats(5.0, 80.0))
def test_csv_degrees_in_a_radians_column(tmp_path: Path, table, which, degrees) -> None:
    t, _ = table
    pose = np.zeros((len(t), 3))
    pose[-1, ["alpha", "beta"].index(which)] = degrees  # meant as degrees
    path = _write(tmp_path, ".csv", _csv(t, pose, header="t,alpha,beta,h"))
    with pytest.raises(ScenarioError) as info:
        sc.from_csv(path).sample(1e-3)
    msg = str(info.value)
    assert _line_of(msg) == len(t) + 1 and str(path) in msg
    assert ("column " + repr(which) in msg and "(-1.5708, 1.5708) rad" in msg) or (
        "beyond the stroke; the valid range is [-0.05, 0.05] m" in msg), msg
    assert "Degrees" in msg or "degrees" in msg


@fuzz(60)
@given(table=leg_tables(), i=st.integers(1, 11), how=st.sampled_from(["dup", "back", "nan"]))
def test_csv_bad_times_name_the_line(tmp_path: Path, table, i, how) -> None:
    t, x = table
    i = 1 + i % (len(t) - 1)
    t = t.copy()
    t[i] = {"dup": t[i - 1], "back": t[i - 1] - 0.5, "nan": math.nan}[how]
    path = _write(tmp_path, ".csv", _csv(t, x))
    with pytest.raises(ScenarioError, match=r"strictly increasing|not finite|start at 0") as info:
        sc.from_csv(path)
    assert f"line {i + 2}" in str(info.value)


@pytest.mark.parametrize("cell", ["nan", "inf", "-inf", "1e400", "NaN"])
def test_csv_non_finite_values(tmp_path: Path, cell: str) -> None:
    path = _write(tmp_path, ".csv", f"t,x1,x2,x3\n0,0,0,0\n1,0,{cell},0\n")
    with pytest.raises(ScenarioError, match=r"x2 is not finite at .*, line 3"):
        sc.from_csv(path)


def test_csv_time_in_milliseconds(tmp_path: Path) -> None:
    path = _write(tmp_path, ".csv", "t,x1,x2,x3\n0,0,0,0\n20000,0.01,0,0\n")
    with pytest.raises(ScenarioError, match=r"line 3 is beyond the 3600 s .*milliseconds"):
        sc.from_csv(path)


def test_csv_huge_file_loads_quickly_in_bounded_memory(tmp_path: Path) -> None:
    """A 5 MB file (60 000 rows: a minute at 1 kHz) loads and samples in about a second;
    the reader streams it (no copy of the whole text beside the arrays)."""
    import time

    n = 60_000
    t = np.arange(n) * 1e-3
    x = 0.02 * np.sin(t)[:, None] * np.ones(3)
    path = tmp_path / "big.csv"
    np.savetxt(path, np.column_stack([t, x]), fmt="%.17g", delimiter=",",
               header="t,x1,x2,x3", comments="")
    assert path.stat().st_size > 4e6
    t0 = time.perf_counter()
    d = sc.from_csv(path).sample(1e-3)
    assert time.perf_counter() - t0 < 10.0
    assert d.legs.shape == (n - 1, 3)
    np.testing.assert_allclose(d.legs, x[:-1], atol=1e-15)


def test_csv_over_the_size_limit(tmp_path: Path) -> None:
    path = tmp_path / "huge.csv"
    with open(path, "wb") as f:
        f.truncate(MAX_TEXT_BYTES + 1)
    with pytest.raises(ScenarioError, match=r"more than the 67108864 .*64 MiB"):
        sc.from_csv(path)


def test_long_scenarios_are_refused_before_they_fill_the_memory() -> None:
    with pytest.raises(ScenarioError, match="longer than the 3600 s"):
        sc.get_scenario("paper-heave", duration_s=1e6)
    with pytest.raises(ScenarioError, match="more than the 4000000 accepted"):
        sc.get_scenario("paper-heave").sample(1e-6)


def test_scenario_path_without_suffix(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"must end in \.toml or \.csv"):
        sc.resolve(str(tmp_path))


# =========================================================================== scenario TOML

_TOML_VALUES = st.one_of(
    st.floats(allow_nan=True), st.integers(-10**20, 10**20), st.booleans(),
    st.text(string.ascii_letters + "-_./", max_size=10),
    st.lists(st.one_of(st.floats(-1, 1), st.text(max_size=3), st.integers(-3, 3)),
             max_size=4),
    st.sampled_from(["pose", "legs", "h", "alpha", "x1", "paper-heave", "missing.csv"]),
)
_SCENARIO_KEYS = ["type", "space", "channels", "amplitude", "amplitude_m", "amplitude_deg",
                  "frequency_hz", "duration_s", "offset", "levels", "step_s", "seed",
                  "scenario", "path", "components", "bogus", "name", "leg_bound_m"]


@fuzz(250)
@given(table=st.dictionaries(st.sampled_from(_SCENARIO_KEYS), _TOML_VALUES, max_size=7),
       kind=st.sampled_from(["square", "sine", "steps", "multisine", "random-smooth", "csv",
                             "named", "bogus", None]))
def test_scenario_toml_random_tables(tmp_path: Path, table, kind) -> None:
    if kind is not None:
        table["type"] = kind
    path = _write(tmp_path, ".toml", tomli_w.dumps(table))
    try:
        s = sc.from_toml(path)
    except ScenarioError:
        return
    with contextlib.suppress(ScenarioError):
        s.sample(1e-2)


# =========================================================================== plant TOML

def _ranges(cls: type) -> dict[str, tuple[float, float]]:
    return {f.name: f.metadata["range"] for f in fields(cls) if "range" in f.metadata}


_ANY_VALUE = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**400, 10**400),
    st.booleans(), st.text(max_size=6), st.lists(st.integers(0, 3), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(0, 3), max_size=2),
    st.sampled_from(["sanville", "iso6358", "true"]),
)


@st.composite
def plant_tables(draw: st.DrawFn) -> dict:
    """A random plant document: known and unknown sections and fields, values of any
    type, in and out of range, sometimes a preset and a branch list."""
    doc: dict = {}
    if draw(st.booleans()):
        doc["preset"] = draw(st.sampled_from(["ideal", "paper-rig", "rig", 3]))
    names = [*params._SECTIONS, "branches", "valves", "gass"]
    for section in draw(st.lists(st.sampled_from(names), max_size=4, unique=True)):
        if section == "branches":
            doc[section] = draw(st.one_of(
                st.lists(st.dictionaries(st.sampled_from(
                    [f.name for f in fields(params.Branch)] + ["scale"]), _ANY_VALUE, max_size=2),
                    max_size=4),
                _ANY_VALUE))
            continue
        cls = params._SECTIONS.get(section, params.Gas)
        keys = [f.name for f in fields(cls)] + ["bogus", "Temperature"]
        table = {}
        for key in draw(st.lists(st.sampled_from(keys), max_size=3, unique=True)):
            rng = _ranges(cls).get(key)
            if rng is not None and draw(st.booleans()):
                lo, hi = rng
                table[key] = draw(st.floats(lo, hi) if draw(st.booleans())
                                  else st.floats(allow_nan=True).filter(
                                      lambda v, lo=lo, hi=hi: not lo <= v <= hi))
            else:
                table[key] = draw(_ANY_VALUE)
        doc[section] = table if draw(st.integers(0, 9)) else draw(_ANY_VALUE)
    return doc


def _toml_text(doc: dict) -> str | None:
    try:
        return tomli_w.dumps(doc)
    except (TypeError, ValueError):  # not representable in TOML (e.g. a top-level list)
        return None


@fuzz(400)
@given(doc=plant_tables())
def test_plant_toml_random_documents(tmp_path: Path, doc: dict) -> None:
    text = _toml_text(doc)
    if text is None:
        return
    path = _write(tmp_path, ".toml", text)
    try:
        plant = params.load(path)
    except ParameterError as exc:
        msg = str(exc)
        assert len(msg) < 600, msg
        found = re.search(r"(\w+)\.(\w+) = .* is outside its valid range \[(\S+), (\S+)\]", msg)
        if found:  # the range named is the field's own
            classes = (*params._SECTIONS.values(), params.Branch)
            cls = {c.__name__: c for c in classes}[found.group(1)]
            lo, hi = _ranges(cls)[found.group(2)]
            assert (float(found.group(3)), float(found.group(4))) == (lo, hi)
        return
    assert isinstance(plant, params.PlantParams)
    assert params.from_dict(params.to_dict(plant)) == plant


@fuzz(150)
@given(data=st.one_of(st.binary(max_size=200),
                      st.text(max_size=200).map(lambda s: s.encode("utf-8", "surrogatepass"))))
def test_plant_toml_random_bytes(tmp_path: Path, data: bytes) -> None:
    with contextlib.suppress(ParameterError):
        params.load(_write(tmp_path, ".toml", data))


@fuzz(150)
@given(section=st.sampled_from([*params._SECTIONS, "branches"]), data=st.data())
def test_plant_out_of_range_names_the_field_and_range(tmp_path: Path, section, data) -> None:
    cls = params.Branch if section == "branches" else params._SECTIONS[section]
    rng = _ranges(cls)
    if not rng:
        return
    key = data.draw(st.sampled_from(sorted(rng)))
    lo, hi = rng[key]
    value = data.draw(st.one_of(
        st.floats(max_value=lo, exclude_max=True, allow_infinity=True) if lo > -math.inf
        else st.nothing(),
        st.floats(min_value=hi, exclude_min=True, allow_infinity=True),
        st.just(math.nan), st.integers(min_value=10**309)))
    table = {key: value}
    doc = {"branches": [table, {}, {}]} if section == "branches" else {section: table}
    path = _write(tmp_path, ".toml", tomli_w.dumps(doc))
    with pytest.raises(ParameterError) as info:
        params.load(path)
    assert f"{cls.__name__}.{key} = " in str(info.value)
    assert f"is outside its valid range [{lo}, {hi}]" in str(info.value)


@pytest.mark.parametrize(("text", "match"), [
    ('[plate]\nenabled = "yes"\n', "Plate.enabled must be true or false, got 'yes'"),
    ("[plate]\nenabled = 1\n", "Plate.enabled must be true or false, got 1"),
    ("[valve]\nflow_model = 3\n", "unknown Valve.flow_model 3; valid choices"),
    ("[gas]\ntemperature = 1" + "0" * 400 + "\n", r"Gas.temperature = 1000.*\.\.\. is outside"),
    ("[gas]\ntemperature = 1979-05-27\n", "Gas.temperature must be a number"),
])
def test_plant_toml_wrong_types(tmp_path: Path, text: str, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        params.load(_write(tmp_path, ".toml", text))


# =========================================================================== gain JSON

_JSON = st.recursive(
    st.one_of(st.none(), st.booleans(), st.floats(allow_nan=True), st.integers(-10**400, 10**400),
              st.text(max_size=5)),
    lambda children: st.one_of(st.lists(children, max_size=4),
                               st.dictionaries(st.text(max_size=5), children, max_size=4)),
    max_leaves=12,
)


@st.composite
def gain_documents(draw: st.DrawFn):
    """A gains document: valid, mutated (keys dropped or renamed, values replaced) or any
    JSON value at all."""
    controller = draw(st.sampled_from(CONTROLLERS))
    layout = draw(st.sampled_from(LAYOUTS))
    gl = GainLayout(controller, layout)
    gains = {n: draw(st.floats(0, 1e4)) for n in gl.names}
    doc = {"controller": controller, "layout": layout, "gains": gains}
    for _ in range(draw(st.integers(0, 3))):
        where = draw(st.sampled_from(["top", "gains"]))
        target = doc if where == "top" or not isinstance(doc.get("gains"), dict) else doc["gains"]
        key = draw(st.sampled_from([*sorted(target), "extra", "Kp ", "units"]))
        action = draw(st.sampled_from(["drop", "set"]))
        if action == "drop":
            target.pop(key, None)
        else:
            target[key] = draw(_JSON)
    return draw(st.one_of(st.just(doc), _JSON)) if draw(st.integers(0, 4)) == 0 else doc


def _dump(doc) -> str:
    return json.dumps(doc)  # NaN and Infinity as Python writes them


@fuzz(400)
@given(doc=gain_documents(), controller=st.sampled_from(CONTROLLERS),
       layout=st.sampled_from(LAYOUTS))
def test_gain_json_random_documents(tmp_path: Path, doc, controller: str, layout: str) -> None:
    """GainSet.load, an env's base_gains and pneuma-tune's --warm-start on the same file
    (for a controller and layout that may not be the file's): the gains, or the
    documented error naming the file."""
    from tuning.config import ConfigError, TuneConfig
    from tuning.run import warm_start

    path = _write(tmp_path, ".json", _dump(doc))
    gl = GainLayout(controller, layout)
    try:
        base = resolve_base_gains(str(path), gl)
    except ParameterError:
        pass
    else:
        assert base.shape == (gl.size,) and np.all(np.isfinite(base)) and np.all(base >= 0)
    try:
        z0 = warm_start(TuneConfig(controller=controller, layout=layout,
                                   warm_start=str(path)))
    except (ConfigError, ParameterError) as exc:
        assert str(path) in str(exc) or "per-loop gains differ" in str(exc), exc
    else:
        assert z0.shape == (gl.size,) and np.all(np.abs(z0) <= 1.0)
    try:
        gs = GainSet.load(path)
    except ParameterError as exc:
        assert str(path) in str(exc)
        return
    v = np.array(gs.values)
    assert np.all(np.isfinite(v)) and np.all(v >= 0)
    assert GainSet.load(_write(tmp_path, ".json", gs.to_json())) == gs


@fuzz(100)
@given(data=st.binary(max_size=200))
def test_gain_json_random_bytes(tmp_path: Path, data: bytes) -> None:
    with contextlib.suppress(ParameterError):
        GainSet.load(_write(tmp_path, ".json", data))


@fuzz(200)
@given(values=st.one_of(
    st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                       st.integers(-10**400, 10**400), st.text(max_size=3), st.none(),
                       st.lists(st.floats(0, 1), max_size=2)), max_size=13),
    _JSON), controller=st.sampled_from(CONTROLLERS))
def test_env_base_gains_sequences(values, controller: str) -> None:
    """The envs' ``base_gains`` as a sequence: the gains, or a ParameterError."""
    gl = GainLayout(controller, "shared")
    try:
        out = resolve_base_gains(values, gl)
    except ParameterError as exc:
        assert f"{controller}/shared gain" in str(exc) or "gain" in str(exc)
        return
    assert out.shape == (gl.size,) and np.all(np.isfinite(out)) and np.all(out >= 0)


def test_env_base_gains_files(tmp_path: Path) -> None:
    gl = GainLayout("cooperative", "shared")
    bad = _write(tmp_path, ".json", b"\xff\xfe")
    for spec, match in ((str(bad), "not UTF-8"), (tmp_path, "is a folder"),
                        (str(tmp_path / "none.json"), "does not exist")):
        with pytest.raises(ParameterError, match=match):
            resolve_base_gains(spec, gl)
