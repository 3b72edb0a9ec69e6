"""A task: what one kind of PneumaGym environment does, as batched functions on rows.

A :class:`Task` owns the spaces, the channel names, the episode source and three
batched functions on rows of a :class:`~pneuma_gym.envs.rows.KernelRows` -- reset
(:meth:`Task.reset_rows`), the half step before the compiled closed loop
(:meth:`Task.prepare`: check the actions, write the kernel's inputs) and the half step
after it (:meth:`Task.finish`: observations, rewards, flags, infos). A single env runs
them on its one row, the native vector env on the rows of all its sub-environments, so
both give bit for bit the same results.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces

from pneuma_gym.controllers.config import Options
from pneuma_gym.envs.config import EnvConfig
from pneuma_gym.envs.episodes import Episode, EpisodeCase, EpisodeSource
from pneuma_gym.envs.rows import KernelRows, Rows, StepBatch
from pneuma_gym.errors import CommandError

#: the keys ``reset(options=...)`` accepts
RESET_OPTION_KEYS = ("case", "suite_case")


class Task(ABC):
    """Spaces, episode source and batched reset / step functions of one env kind.

    Parameters
    ----------
    config : EnvConfig
        The shared arguments.
    demand_options : PIDOptions, CooperativeOptions or None
        The options every sampled demand is checked against (None: no check).

    Attributes
    ----------
    observation_space, action_space : gymnasium.spaces.Box
    observation_names : tuple of str
        One readable name per observation channel (:mod:`pneuma_gym.envs.features`).
    source : EpisodeSource
    """

    #: the title of rendered frames
    title: ClassVar[str] = ""
    observation_space: spaces.Box
    action_space: spaces.Box
    observation_names: tuple[str, ...]

    def __init__(self, config: EnvConfig, demand_options: Options | None) -> None:
        self.config = config
        self.solver = config.solver
        self.weights = config.weights
        self.source = EpisodeSource(config.scenario_list, config.plant, config.randomization,
                                    config.solver, demand_options, config.suite)

    @abstractmethod
    def make_rows(self, b: int) -> KernelRows:
        """Empty storage for ``b`` episodes of this task.

        Parameters
        ----------
        b : int
            Number of rows (1 for a single env, ``num_envs`` for a vector env).

        Returns
        -------
        KernelRows
        """

    # --- reset ----------------------------------------------------------------------
    def episode(self, rng: np.random.Generator, options: Mapping[str, Any] | None
                ) -> Episode:
        """The episode a reset plays: ``options["case"]`` (an :class:`EpisodeCase`) or
        ``options["suite_case"]`` (a case index of the env's suite) if given, else a draw
        from ``rng``.

        Raises
        ------
        ValueError
            An unknown option key (naming the valid ones).
        TypeError
            ``options`` not a mapping, or a case that is not an EpisodeCase.
        """
        case = reset_case(options)
        if case is not None:
            return self.source.from_case(case)
        if options and options.get("suite_case") is not None:
            return self.source.suite_episode(options["suite_case"])
        return self.source.draw(rng)

    def reset_rows(self, rows: KernelRows, idx: np.ndarray,
                   rngs: Sequence[np.random.Generator],
                   options: Sequence[Mapping[str, Any] | None] | None = None
                   ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Start a new episode in each row of ``idx``.

        Parameters
        ----------
        rows : KernelRows
        idx : ndarray, shape (m,), int
            The rows to reset.
        rngs : sequence of numpy.random.Generator, length m
            The generator each row draws its episode from.
        options : sequence of (mapping or None), length m, or None
            The reset options of each row (see :data:`RESET_OPTION_KEYS`).

        Returns
        -------
        obs : ndarray, shape (m, O), float32
        info : dict of str to ndarray, shape (m,)
            ``"scenario"``: the scenario names (object). The step each episode's plant
            takes is its ``Episode.solver`` (the env's, or finer for a stiff plant), the
            step the rows take :attr:`solver`: the rows of a vector env step together at
            the finest of their episodes'.

        Raises
        ------
        ValueError, TypeError
            A bad option of any row (:meth:`episode`); no row is loaded then and every
            generator is back at its state before the call.
        """
        opts = options if options is not None else [None] * len(idx)
        # every episode first, then the rows: a bad option leaves every row, and every
        # generator, as it was
        saved = [rng.bit_generator.state for rng in rngs]
        try:
            episodes = [self.episode(rng, opt) for rng, opt in zip(rngs, opts, strict=True)]
        except Exception:
            for rng, state in zip(rngs, saved, strict=True):
                rng.bit_generator.state = state
            raise
        for i, episode in zip(idx.tolist(), episodes, strict=True):
            rows.load(i, episode)
        # the rows step together, at the finest physics step any loaded episode needs
        self.solver = min((ep.solver or self.config.solver for ep in rows.episodes
                           if ep is not None), key=lambda s: s.physics_dt,
                          default=self.config.solver)
        self.start(rows, idx)
        return self.observe(rows, idx), {"scenario": rows.scenario_names(idx)}

    @abstractmethod
    def start(self, rows: KernelRows, idx: np.ndarray) -> None:
        """Set the task's own state of the freshly loaded rows ``idx`` (m,) to the start
        of their episodes."""

    @abstractmethod
    def observe(self, rows: KernelRows, idx: Rows) -> np.ndarray:
        """Observations of rows ``idx``.

        Returns
        -------
        ndarray, shape (m, O), float32
        """

    # --- the two halves of a step -----------------------------------------------------
    @abstractmethod
    def prepare(self, rows: KernelRows, idx: Rows, actions: np.ndarray) -> None:
        """Check ``actions`` (m, *action shape) of rows ``idx`` and write the inputs of
        the next kernel call (``rows.lengths`` 0 for the other rows).

        Raises
        ------
        CommandError
            NaN/inf actions, a wrong shape or not real numbers (:func:`check_actions`);
            nothing is written then.
        RuntimeError
            A row whose episode has ended.
        """

    @abstractmethod
    def finish(self, rows: KernelRows, idx: Rows) -> StepBatch:
        """Close the step of rows ``idx`` after the kernel ran.

        Returns
        -------
        StepBatch
            Observations, rewards, flags and infos of the m rows.
        """

    # --- rendering ------------------------------------------------------------------
    @abstractmethod
    def view(self, rows: KernelRows, i: int) -> tuple[np.ndarray, np.ndarray, str]:
        """What to draw of row ``i``.

        Returns
        -------
        legs, demand : ndarray, shape (3,)
            Leg positions and leg demands, m.
        title : str
        """


def reset_case(options: Mapping[str, Any] | None) -> EpisodeCase | None:
    """The episode case of reset ``options``, or None.

    Raises
    ------
    ValueError
        An unknown key, naming the valid ones.
    TypeError
        ``options`` is not a mapping, or ``"case"`` is not an EpisodeCase.
    """
    if not options:
        return None
    if not isinstance(options, Mapping):
        raise TypeError(f"reset options must be a dict, got {type(options).__name__}")
    for key in options:
        if key not in RESET_OPTION_KEYS:
            raise ValueError(f"unknown reset option {key!r}; valid keys: "
                             f"{', '.join(RESET_OPTION_KEYS)}")
    case = options.get("case")
    if case is not None and not isinstance(case, EpisodeCase):
        raise TypeError(f"reset option 'case' must be an EpisodeCase, got {case!r}")
    return case


#: numpy dtype kinds an action may have (bool, signed and unsigned int, float)
REAL_KINDS = "biuf"


def _shown(value: Any, limit: int = 80) -> str:
    text = " ".join(repr(value).split())  # one line: numpy wraps long arrays
    return text if len(text) <= limit else text[: limit - 3] + "..."


#: the Python and numpy scalars an object array of actions may hold
_REAL_SCALARS = (bool, int, float, np.bool_, np.integer, np.floating)


def action_array(actions: Any, shape: tuple[int, ...], what: str = "action",
                 batch: bool = False) -> np.ndarray:
    """``actions`` as a float64 array of ``shape`` (``batch``: of shape (m, *shape) for any
    m), or a clear error.

    Parameters
    ----------
    actions : array_like
        Real numbers (any bool, int or float dtype; lists and object arrays of numbers
        too).
    shape : tuple of int
        The shape ``actions`` must have (``batch``: the shape of each of its rows).
    what : str
        What ``actions`` is, for the messages (``"action"``, ``"actions"``).
    batch : bool
        ``actions`` is a batch of m actions of ``shape``.

    Returns
    -------
    ndarray, shape ``shape`` or (m, *shape), float64

    Raises
    ------
    CommandError
        Not an array of real numbers (strings, complex numbers, None, a ragged list) or
        of the wrong shape; the message names the value (or its shape) and the shape
        wanted.
    """
    try:
        a = np.asarray(actions)
        if a.dtype.kind == "O":
            # numpy would turn None into NaN and "1.5" into 1.5: name the element
            odd = next((x for x in a.flat if not isinstance(x, _REAL_SCALARS)), a)
            if odd is not a:
                raise CommandError(
                    f"{what} must be real numbers (bool, int or float) of shape {shape}, "
                    f"got {_shown(odd)} ({type(odd).__name__}) in {_shown(actions)}")
            a = a.astype(np.float64)
    except CommandError:
        raise
    except (TypeError, ValueError):
        raise CommandError(f"{what} must be an array of real numbers of shape {shape}, "
                           f"got {_shown(actions)}") from None
    if a.dtype.kind not in REAL_KINDS:
        raise CommandError(f"{what} must be real numbers (bool, int or float) of shape "
                           f"{shape}, got dtype {a.dtype}: {_shown(actions)}")
    got = a.shape[1:] if batch and a.ndim else a.shape
    if got != shape or (batch and not a.ndim):
        raise CommandError(f"{what} must have shape {shape}, got shape {got}")
    return a.astype(np.float64, copy=False)


def check_actions(actions: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Checked, clipped actions.

    Parameters
    ----------
    actions : array_like, shape (m, *shape)
    shape : tuple of int
        The action shape of one env.

    Returns
    -------
    ndarray, shape (m, *shape), float64
        Clipped to [-1, 1] (documented in each env).

    Raises
    ------
    CommandError
        NaN/inf (naming the first bad action), a wrong shape or not real numbers
        (:func:`action_array`). The check writes nothing, so a caller that checks first
        leaves its state as it was.
    """
    a = action_array(actions, shape, batch=True)
    finite = np.isfinite(a).reshape(a.shape[0], -1).all(axis=1)
    if not finite.all():
        raise CommandError(f"action must be finite, got {a[np.argmin(finite)]}")
    return np.clip(a, -1.0, 1.0)
