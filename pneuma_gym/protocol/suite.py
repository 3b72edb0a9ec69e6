"""Benchmark suites: the :class:`Suite` record and its quick variants.

A :class:`Suite` is a named, versioned tuple of cases belonging to one split (``train``,
``val`` or ``test``); its construction checks that every seed lies in the split's declared
range of :data:`~pneuma_gym.protocol.tables.SEED_RANGES`, so suites of different splits
cannot share a seed. :func:`quick_variant` derives a short suite from a full one.
"""

from __future__ import annotations

import numbers
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

from pneuma_gym.errors import ParameterError, unknown_choice
from pneuma_gym.protocol.cases import Case, RealizedCase, realize
from pneuma_gym.protocol.tables import FAMILIES, RANDOMIZATION_V0, SEED_RANGES, SPLITS
from pneuma_gym.randomization import DomainRandomization


def suite_name(split: str, version: str, quick: bool = False) -> str:
    """``"<split>-<version>"``, with ``"-quick"`` appended for a quick variant."""
    return f"{split}-{version}" + ("-quick" if quick else "")


@dataclass(frozen=True)
class Suite:
    """A named, versioned list of cases of one split.

    Attributes
    ----------
    name : str
        :func:`suite_name` of split, version and quick, e.g. ``"train-v0-quick"``.
    version : str
        e.g. ``"v0"``; changing a suite means a new version.
    split : str
        One of :data:`SPLITS`.
    cases : tuple of Case
        At least one; ids unique.
    quick : bool
        A quick variant: a few of the full suite's cases, shortened.
    description : str
        One line on what the suite is for.
    randomization : DomainRandomization
        Ranges of the plant draws.
    generator : str or None
        For a fixed sample of a procedural suite
        (:class:`~pneuma_gym.protocol.procedural.ProceduralSuite`): the generator's name;
        the cases are its first ``len(cases)`` draws and the name is
        ``"<generator>@<len(cases)>"``. None for a defined suite.

    Raises
    ------
    ParameterError
        Inconsistent name, unknown split, no cases, repeated case ids, or a seed outside
        the split's range in :data:`SEED_RANGES` (the message names the case, the seed and
        the range).
    """

    name: str
    version: str
    split: str
    cases: tuple[Case, ...]
    quick: bool = False
    description: str = ""
    randomization: DomainRandomization = field(default=RANDOMIZATION_V0, repr=False)
    generator: str | None = None

    def __post_init__(self) -> None:
        if self.split not in SPLITS:
            raise ParameterError(unknown_choice("split", str(self.split), SPLITS))
        cases = tuple(self.cases)
        self._check_name(cases)
        if not cases or not all(isinstance(c, Case) for c in cases):
            raise ParameterError(f"suite {self.name!r} needs a non-empty sequence of Case")
        ids = [c.case_id for c in cases]
        repeated = sorted({i for i in ids if ids.count(i) > 1})
        if repeated:
            raise ParameterError(f"suite {self.name!r}: repeated case ids {repeated}")
        for case in cases:
            for kind, seed in case.seeds().items():
                allowed = SEED_RANGES[self.split][kind]
                if seed is not None and seed not in allowed:
                    raise ParameterError(
                        f"suite {self.name!r}, case {case.case_id!r}: {kind} seed {seed} is "
                        f"outside the {self.split} range {allowed.start}..{allowed.stop - 1}"
                    )
        object.__setattr__(self, "cases", cases)

    def _check_name(self, cases: tuple[Case, ...]) -> None:
        """The name must be ``split-version[-quick]`` (or ``generator@N`` for a sample)."""
        if self.generator is not None:
            expected = f"{self.generator}@{len(cases)}"
            form = "generator@number-of-cases"
        else:
            expected = suite_name(self.split, self.version, self.quick)
            form = "split-version[-quick]"
        if self.name != expected:
            raise ParameterError(f"suite name {self.name!r} must be {expected!r} ({form})")

    def __len__(self) -> int:
        return len(self.cases)

    def __iter__(self) -> Iterator[Case]:
        return iter(self.cases)

    @property
    def case_ids(self) -> tuple[str, ...]:
        """The case ids, in suite order."""
        return tuple(c.case_id for c in self.cases)

    @property
    def families(self) -> tuple[str, ...]:
        """The families present, in :data:`FAMILIES` order (others, such as the ``user``
        family of a suite file's trajectories, after them)."""
        present = {c.family for c in self.cases}
        others = sorted(present - set(FAMILIES))  # a suite file's "user" cases
        return (*(f for f in FAMILIES if f in present), *others)

    @property
    def duration_s(self) -> float:
        """Total simulated time of one pass over the suite, s."""
        return float(sum(c.build_scenario().duration_s for c in self.cases))

    def realize(self, index: int) -> RealizedCase:
        """Case ``index`` realised (:func:`realize` with the suite's randomisation).

        Parameters
        ----------
        index
            ``0 <= index < len(suite)``.

        Returns
        -------
        RealizedCase

        Raises
        ------
        ParameterError
            ``index`` out of range.
        """
        if (isinstance(index, bool) or not isinstance(index, numbers.Integral)
                or not 0 <= index < len(self.cases)):
            raise ParameterError(
                f"case index {index!r} out of range for suite {self.name!r} "
                f"(0..{len(self.cases) - 1})"
            )
        return realize(self.cases[int(index)], self.randomization)

    def realize_all(self) -> list[RealizedCase]:
        """Every case realised, in suite order."""
        return [realize(c, self.randomization) for c in self.cases]


def quick_variant(parent: Suite, picks: Sequence[tuple[str, float]],
                  description: str = "") -> Suite:
    """A quick suite: some of ``parent``'s cases, same ids and seeds, shorter.

    Parameters
    ----------
    parent
        A full suite.
    picks
        ``(case_id, duration_s)`` pairs, durations in s.
    description
        One line on the variant.

    Returns
    -------
    Suite
        Named ``suite_name(parent.split, parent.version, quick=True)``.

    Raises
    ------
    ParameterError
        A case id that ``parent`` lacks (with the valid ones).
    """
    by_id = {c.case_id: c for c in parent.cases}
    cases = []
    for case_id, duration_s in picks:
        if case_id not in by_id:
            raise ParameterError(unknown_choice(f"case of suite {parent.name!r}", case_id,
                                                by_id))
        cases.append(by_id[case_id].with_duration(duration_s))
    return Suite(name=suite_name(parent.split, parent.version, quick=True),
                 version=parent.version, split=parent.split, cases=tuple(cases), quick=True,
                 description=description, randomization=parent.randomization)
