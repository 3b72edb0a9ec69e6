"""Suites of the user's own trajectories and plants: suite files (TOML).

A suite file lists cases like the registered suites' (``docs/benchmark-protocol.md``,
"Your own suites")::

    description = "rig 1, March logs"     # optional
    split = "test"                        # train | val | test (default test)

    [[case]]
    id = "heave-3"                        # unique in the file
    scenario = "logs/heave-3.csv"         # CSV/TOML file (relative to this file) or a
                                          # registered scenario name
    plant = "runs/fit/fitted_plant.toml"  # preset or plant TOML (default "paper-rig")
    plant_seed = 21000                    # optional: a v0 draw around the plant
    sensor_seed = 25000

:func:`load_suite` reads one into a :class:`UserSuite` (a :class:`Suite` whose cases are
:class:`UserCase`); :func:`pneuma_gym.protocol.resolve_suite` does so for every name
ending in ``.toml``. The seeds must lie in the split's ranges of
:data:`~pneuma_gym.protocol.tables.SEED_RANGES`, as in every suite. Every file the suite
reads (the suite file, its scenario files and the CSV files they name, its plant files)
is hashed (SHA-256 of its bytes, :attr:`UserSuite.files`); the suite's fingerprint covers
them and :func:`changed_files` names the files that changed since a recorded set.
Physics level: nothing here imports gymnasium.
"""

from __future__ import annotations

import hashlib
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pneuma_gym import params, scenarios
from pneuma_gym.errors import ParameterError, ScenarioError, unknown_choice
from pneuma_gym.params import PRESETS, PlantParams
from pneuma_gym.protocol.cases import Case, _freeze, _seed, realize
from pneuma_gym.protocol.suite import Suite
from pneuma_gym.protocol.tables import FAMILIES, SEED_RANGES, SPLITS
from pneuma_gym.toml_files import read_text

USER_FAMILY = "user"
"""The family of a case whose scenario comes from a file."""

SUITE_FILE_SUFFIX = ".toml"
"""A suite name ending in this is a suite file (:func:`is_suite_file`)."""

SUITE_KEYS: tuple[str, ...] = ("description", "split", "case")
"""The top-level keys of a suite file."""

CASE_KEYS: tuple[str, ...] = ("id", "scenario", "overrides", "family", "plant",
                              "plant_seed", "sensor_seed")
"""The keys of a ``[[case]]`` table."""

_SCENARIO_SUFFIXES = (".csv", ".toml")


def is_suite_file(name: object) -> bool:
    """Whether a suite name names a suite file (a string ending in ``.toml``)."""
    return isinstance(name, str) and name.endswith(SUITE_FILE_SUFFIX)


def _digest(path: Path, what: str) -> str:
    """SHA-256 (hex) of a file's bytes; ParameterError naming the file if unreadable."""
    read_text(path, what, ParameterError)  # missing, folder, too large, not UTF-8
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _family_of(scenario: str) -> str | None:
    """The first family whose registered scenarios include ``scenario``."""
    return next((f for f, names in FAMILIES.items() if scenario in names), None)


@dataclass(frozen=True)
class UserCase(Case):
    """A case of a suite file: a scenario from a file or the registry, a plant from a
    preset or a plant file.

    Attributes
    ----------
    case_id, family, overrides, plant_seed, sensor_seed
        As :class:`~pneuma_gym.protocol.cases.Case`; ``family`` is :data:`USER_FAMILY`
        for a scenario file, else the registered scenario's family.
    scenario : str
        A registered scenario name, or the scenario file's path as the suite file gives
        it (relative to the suite file).
    plant : str
        A preset name, or the plant file's path as the suite file gives it.
    files : tuple of (str, str)
        ``(path relative to the suite file, SHA-256)`` of every file the case reads.
    scenario_data : Scenario or None
        The scenario read from the file (None for a registered name).
    plant_data : PlantParams or None
        The plant read from the plant file (None for a preset).

    Raises
    ------
    ParameterError
        An empty id, a bad seed, a registered scenario outside its family, a seeded
        registered scenario without its seed, an unknown preset or override.
    """

    files: tuple[tuple[str, str], ...] = ()
    scenario_data: scenarios.Scenario | None = field(default=None, compare=False,
                                                     repr=False)
    plant_data: PlantParams | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.case_id, str) or not self.case_id:
            raise ParameterError(f"case_id must be a non-empty string, got {self.case_id!r}")
        where = f"case {self.case_id!r}"
        pairs = (self.overrides.items() if isinstance(self.overrides, Mapping)
                 else self.overrides)
        frozen = tuple(sorted((str(key), _freeze(value, where)) for key, value in pairs))
        object.__setattr__(self, "overrides", frozen)
        object.__setattr__(self, "plant_seed",
                           _seed("plant_seed", self.plant_seed, where, optional=True))
        object.__setattr__(self, "sensor_seed", _seed("sensor_seed", self.sensor_seed, where))
        object.__setattr__(self, "files", tuple((str(p), str(d)) for p, d in self.files))
        if self.scenario_data is None:
            allowed = FAMILIES.get(self.family, ())
            if self.scenario not in allowed:
                raise ParameterError(
                    f"{where}: scenario {self.scenario!r} is not in family {self.family!r}")
            base = scenarios.get_scenario(self.scenario)
            if "seed" in base.params and "seed" not in self.override_dict:
                raise ParameterError(f"{where}: scenario {self.scenario!r} is seeded; give "
                                     "its seed as an override")
        elif self.family != USER_FAMILY:
            raise ParameterError(f"{where}: a scenario file's family is {USER_FAMILY!r}, "
                                 f"got {self.family!r}")
        if "seed" in self.override_dict:
            _seed("scenario seed", self.override_dict["seed"], where)
        if self.plant_data is None and self.plant not in PRESETS:
            raise ParameterError(f"{where}: " + unknown_choice("plant preset",
                                                                str(self.plant), PRESETS))
        self.build_scenario()

    def build_scenario(self) -> scenarios.Scenario:
        """The case's scenario: the file's (with the overrides) or the registry's."""
        if self.scenario_data is None:
            return super().build_scenario()
        overrides = self.override_dict
        return self.scenario_data.with_overrides(**overrides) if overrides \
            else self.scenario_data

    def base_plant(self) -> PlantParams:
        """The plant file's parameters, or the preset."""
        return self.plant_data if self.plant_data is not None else super().base_plant()


@dataclass(frozen=True)
class UserSuite(Suite):
    """A suite read from a suite file (:func:`load_suite`).

    Attributes
    ----------
    name : str
        The suite file as it was named (e.g. ``"my-suite.toml"``); naming it again
        resolves the same file.
    version : str
        ``"user"``.
    path : str
        The suite file, absolute.
    files : tuple of (str, str)
        ``(path, SHA-256)`` of the suite file (its own file name) and of every file its
        cases read (relative to the suite file), each once, in the order first read.
    title : str
        The suite file's stem (what the fingerprint records instead of the path).
    """

    path: str = ""
    files: tuple[tuple[str, str], ...] = ()
    title: str = ""

    def _check_name(self, cases: tuple[Case, ...]) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ParameterError(f"a suite file's name must be a non-empty path, got "
                                 f"{self.name!r}")

    @property
    def file_digests(self) -> dict[str, str]:
        """:attr:`files` as a dict: path relative to the suite file -> SHA-256."""
        return dict(self.files)


def _join(folder: Path, value: str | Path) -> Path:
    """``value`` relative to ``folder`` (as it stands if absolute), ``..`` folded away so
    that a folder still to be created may be passed through."""
    value = Path(value)
    return value if value.is_absolute() else Path(os.path.normpath(folder / value))


def _relative(path: Path, folder: Path) -> str:
    """``path`` relative to ``folder`` (POSIX separators), absolute if on another drive."""
    try:
        return Path(os.path.relpath(path, folder)).as_posix()
    except ValueError:
        return path.as_posix()


def _scenario_file(value: str, folder: Path, where: str
                   ) -> tuple[scenarios.Scenario, list[tuple[str, str]]]:
    """Read a scenario file named in a suite file; returns it and the files it read."""
    path = _join(folder, value)
    try:
        scenario = scenarios.resolve(path)
    except (ScenarioError, ParameterError) as exc:
        raise ParameterError(f"{where}, field 'scenario': {exc}") from None
    read = [(_relative(path, folder), _digest(path, "scenario file"))]
    if path.suffix == ".toml":  # a TOML scenario of type "csv" reads a CSV file too
        try:
            table = tomllib.loads(path.read_text(encoding="utf-8-sig"))
        except (OSError, ValueError):
            table = {}
        if table.get("type") == "csv" and isinstance(table.get("path"), str):
            csv_path = _join(path.parent, table["path"])
            read.append((_relative(csv_path, folder), _digest(csv_path, "demand file")))
    return scenario, read


def _case(table: Any, i: int, folder: Path, source: str) -> UserCase:
    """The ``i``-th ``[[case]]`` table of the suite file ``source`` as a case."""
    at = f"{source}, case[{i}]"
    if not isinstance(table, dict):
        raise ParameterError(f"{at}: must be a table ([[case]]), got {table!r}")
    for key in table:
        if key not in CASE_KEYS:
            raise ParameterError(f"{at}: " + unknown_choice("case key", key, CASE_KEYS))
    case_id = table.get("id")
    if not isinstance(case_id, str) or not case_id:
        raise ParameterError(f"{at}, field 'id': a non-empty string is required, got "
                             f"{case_id!r}")
    where = f"{at} ({case_id!r})"
    for key in ("scenario", "sensor_seed"):
        if key not in table:
            raise ParameterError(f"{where}: missing field {key!r}")
    scenario = table["scenario"]
    if not isinstance(scenario, str) or not scenario:
        raise ParameterError(f"{where}, field 'scenario': a registered name or a .csv/.toml "
                             f"path is required, got {scenario!r}")
    overrides = table.get("overrides", {})
    if not isinstance(overrides, dict):
        raise ParameterError(f"{where}, field 'overrides': a table is required, got "
                             f"{overrides!r}")
    files: list[tuple[str, str]] = []
    data: scenarios.Scenario | None = None
    if scenario.endswith(_SCENARIO_SUFFIXES):
        data, files = _scenario_file(scenario, folder, where)
        family = table.get("family", USER_FAMILY)
    else:
        if scenario not in scenarios.SCENARIOS:
            raise ParameterError(
                f"{where}, field 'scenario': " + unknown_choice(
                    "scenario", scenario, scenarios.SCENARIOS)
                + " (or a .csv/.toml file, see docs/trajectories.md)")
        family = table.get("family", _family_of(scenario))
        if family is None:
            raise ParameterError(f"{where}, field 'scenario': {scenario!r} belongs to no "
                                 f"family of the protocol ({', '.join(FAMILIES)})")
    plant = table.get("plant", "paper-rig")
    plant_data: PlantParams | None = None
    if not isinstance(plant, str) or not plant:
        raise ParameterError(f"{where}, field 'plant': a preset name or a .toml path is "
                             f"required, got {plant!r}")
    if plant.endswith(".toml"):
        plant_path = _join(folder, plant)
        try:
            plant_data = params.resolve(plant_path)
        except ParameterError as exc:
            raise ParameterError(f"{where}, field 'plant': {exc}") from None
        files.append((_relative(plant_path, folder), _digest(plant_path, "parameter file")))
    elif plant not in PRESETS:
        raise ParameterError(f"{where}, field 'plant': " + unknown_choice(
            "plant preset", plant, PRESETS) + " (or a plant .toml file)")
    try:
        case = UserCase(case_id=case_id, family=family, scenario=scenario,
                        overrides=overrides, plant_seed=table.get("plant_seed"),
                        sensor_seed=table["sensor_seed"], plant=plant, files=tuple(files),
                        scenario_data=data, plant_data=plant_data)
        realize(case).demand()  # the demand fits the realised plant's stroke
    except (ParameterError, ScenarioError) as exc:
        text = str(exc).removeprefix(f"case {case_id!r}: ")
        raise ParameterError(f"{where}: {text}") from None
    return case


def load_suite(path: str | Path, *, text: str | None = None,
               name: str | None = None) -> UserSuite:
    """Read a suite file.

    Parameters
    ----------
    path : str or pathlib.Path
        The suite file; the paths it names are relative to its folder.
    text : str, optional
        The file's text, read instead of the file (to check a suite before writing it:
        ``pneuma-tune suite new``).
    name : str, optional
        The suite's name (default: ``str(path)``).

    Returns
    -------
    UserSuite
        Its cases realise and sample for their plants (checked here).

    Raises
    ------
    ParameterError
        One line naming the file and the case (``case[i]``) and field: a missing or
        unreadable file, invalid TOML, an unknown key or split, a repeated case id, a bad
        CSV row or TOML scenario (with the file and line), a plant out of range, a seed
        outside the split's range, a demand beyond the plant's stroke.
    """
    path = Path(path)
    source = str(path)
    if text is None:
        text = read_text(path, "suite file", ParameterError)
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
    else:
        digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"suite file {source!r} is not valid TOML: {exc}") from None
    for key in data:
        if key not in SUITE_KEYS:
            raise ParameterError(f"{source}: " + unknown_choice("suite key", key, SUITE_KEYS))
    split = data.get("split", "test")
    if split not in SPLITS:
        raise ParameterError(f"{source}, field 'split': " + unknown_choice(
            "split", str(split), SPLITS))
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ParameterError(f"{source}, field 'description': a string is required, got "
                             f"{description!r}")
    tables = data.get("case")
    if not isinstance(tables, list) or not tables:
        raise ParameterError(f"{source}: no cases; give at least one [[case]] table (id, "
                             "scenario, sensor_seed)")
    folder = path.parent
    cases: list[UserCase] = []
    first: dict[str, int] = {}
    for i, table in enumerate(tables):
        case = _case(table, i, folder, source)
        if case.case_id in first:
            raise ParameterError(f"{source}, case[{i}], field 'id': {case.case_id!r} is "
                                 f"also the id of case[{first[case.case_id]}]; case ids "
                                 "must be unique")
        first[case.case_id] = i
        for kind, seed in case.seeds().items():
            allowed = SEED_RANGES[split][kind]
            if seed is not None and seed not in allowed:
                field_name = {"scenario": "overrides.seed"}.get(kind, f"{kind}_seed")
                raise ParameterError(
                    f"{source}, case[{i}] ({case.case_id!r}), field {field_name!r}: {seed} "
                    f"is outside the {split} {kind} seeds {allowed.start}..{allowed.stop - 1}")
        cases.append(case)
    files: dict[str, str] = {path.name: digest}
    for case in cases:
        files.update({p: d for p, d in case.files if p not in files})
    return UserSuite(name=name or source, version="user", split=split, cases=tuple(cases),
                     description=description or f"suite file {path.name}",
                     path=str(path.resolve()), files=tuple(files.items()),
                     title=path.stem)


def current_digests(suite: UserSuite) -> dict[str, str | None]:
    """The SHA-256 of each of the suite's files as they are now (None: unreadable)."""
    folder = Path(suite.path).parent
    now: dict[str, str | None] = {}
    for rel, _ in suite.files:
        target = _join(folder, rel)
        try:
            now[rel] = hashlib.sha256(target.read_bytes()).hexdigest()
        except OSError:
            now[rel] = None
    return now


def changed_files(recorded: Mapping[str, str], now: Mapping[str, str | None]
                  ) -> list[str]:
    """The files whose SHA-256 differs between two records, one phrase each.

    Parameters
    ----------
    recorded, now : mapping of str to str
        Path (relative to the suite file) -> SHA-256, e.g. :attr:`UserSuite.file_digests`
        recorded by a run and that of the suite as it is now.

    Returns
    -------
    list of str
        E.g. ``"logs/a.csv (changed)"``, ``"b.csv (no longer named)"``,
        ``"c.csv (newly named)"``; empty when nothing changed.
    """
    out = []
    for rel, digest in recorded.items():
        if rel not in now:
            out.append(f"{rel} (no longer named)")
        elif now[rel] is None:
            out.append(f"{rel} (missing)")
        elif now[rel] != digest:
            out.append(f"{rel} (changed)")
    out += [f"{rel} (newly named)" for rel in now if rel not in recorded]
    return out


def suite_text(scenario_files: Sequence[str | Path], plant: str | Path, out: str | Path,
               *, split: str = "test", randomize: bool = False,
               description: str = "") -> str:
    """The text of a suite file with one case per scenario file (``suite new``).

    Parameters
    ----------
    scenario_files : sequence of str or pathlib.Path
        CSV or TOML scenario files (paths as the caller names them); the case id is the
        file stem.
    plant : str or pathlib.Path
        A preset name or a plant TOML file.
    out : str or pathlib.Path
        Where the suite file will be; the paths are written relative to its folder.
    split : str
        One of :data:`SPLITS`; the seeds are taken from the start of its ranges: case k
        gets sensor seed ``start + k`` (and with ``randomize``, plant seed ``start + k``).
    randomize : bool
        Draw each case's plant around ``plant`` (v0 randomisation) instead of using it
        as it is.
    description : str
        The suite's description.

    Returns
    -------
    str
        TOML text; :func:`load_suite` with ``text=`` checks it.

    Raises
    ------
    ParameterError
        No scenario, a name that is not a .csv/.toml file, a repeated file stem, an
        unknown split, too many cases for the split's seed range.
    """
    if split not in SPLITS:
        raise ParameterError(unknown_choice("--split", str(split), SPLITS))
    if not scenario_files:
        raise ParameterError("--scenarios: give at least one .csv or .toml scenario file")
    folder = Path(out).absolute().parent
    seeds = SEED_RANGES[split]
    if len(scenario_files) > min(len(seeds["sensor"]), len(seeds["plant"])):
        raise ParameterError(f"--scenarios: {len(scenario_files)} files are more cases than "
                             f"the {split} seed ranges hold")
    ids: dict[str, str] = {}
    lines = [f"description = {_toml_string(description)}"] if description else []
    lines += [f"split = {_toml_string(split)}", ""]
    plant = str(plant)
    if plant.endswith(".toml"):
        plant = _relative(Path(plant).absolute(), folder)
    for k, item in enumerate(scenario_files):
        path = Path(item)
        if path.suffix not in _SCENARIO_SUFFIXES:
            raise ParameterError(f"--scenarios: {str(item)!r} is not a .csv or .toml "
                                 "scenario file (see docs/trajectories.md)")
        if path.stem in ids:
            raise ParameterError(f"--scenarios: {str(item)!r} gives the case id "
                                 f"{path.stem!r}, as {ids[path.stem]!r} does; case ids "
                                 "(the file stems) must be unique: rename one file")
        ids[path.stem] = str(item)
        lines += ["[[case]]", f"id = {_toml_string(path.stem)}",
                  f"scenario = {_toml_string(_relative(path.absolute(), folder))}",
                  f"plant = {_toml_string(plant)}"]
        if randomize:
            lines.append(f"plant_seed = {seeds['plant'].start + k}")
        lines += [f"sensor_seed = {seeds['sensor'].start + k}", ""]
    return "\n".join(lines)


def _toml_string(value: str) -> str:
    """A TOML basic string."""
    escaped = value.replace("\\", "\\\\").replace('"', '\\"')
    escaped = "".join(c if c.isprintable() else f"\\u{ord(c):04x}" for c in escaped)
    return f'"{escaped}"'
