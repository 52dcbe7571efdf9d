"""Typed records of what ``axes.json`` carries besides the vectors: an axis's metrics and its
prediction entry (the population reference is in :mod:`stimuli.reference`).

They are produced by the analysis (:mod:`analysis.discriminant`, :mod:`analysis.extrapolation`) and
read by the report, the command lines, ``predict`` and the viewer, so each key is spelt here only.
Each record is a frozen dataclass with ``to_dict()`` (the JSON entry, keys in the order the file has
always had; NaN and infinity become ``null``) and ``from_dict(data, where)``, which checks every entry
it reads and raises :class:`ValueError` with ``where`` and the key in the message. Keys a record does
not know are ignored, so that a file written by a newer version can still be read.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


def plain(value: Any) -> Any:
    """JSON-ready copy: numpy scalars and arrays to Python, tuples to lists, NaN and inf to None."""
    import numpy as np

    if hasattr(value, "to_dict"):
        return value.to_dict()
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [plain(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


# ----------------------------------------------------------------------------------------------
def number(value: Any, where: str, *, positive: bool = False, optional: bool = False,
           integer: bool = False) -> Any:
    """A finite number read from a file (``None`` allowed with ``optional``), else ValueError."""
    if value is None and optional:
        return None
    if (isinstance(value, bool) or not isinstance(value, (int, float))
            or not math.isfinite(value)):
        raise ValueError(f"{where} must be a finite number, got {value!r}.")
    if positive and value <= 0:
        raise ValueError(f"{where} must be positive, got {value!r}.")
    if integer:
        if not float(value).is_integer():
            raise ValueError(f"{where} must be a whole number, got {value!r}.")
        return int(value)
    return float(value)


def numbers(value: Any, where: str, *, length: int | None = None) -> tuple[float, ...]:
    """A non-empty list of finite numbers read from a file (of ``length`` entries if given)."""
    if not isinstance(value, list) or not value:
        raise ValueError(f"{where} must be a non-empty list of numbers.")
    out = tuple(number(v, where) for v in value)
    if length is not None and len(out) != length:
        raise ValueError(f"{where} must have {length} entries, got {len(out)}.")
    return out


def _pair(value: Any, where: str, *, optional: bool = False) -> tuple[float, float] | None:
    """[lowest, highest] with lowest < highest (or None with ``optional``)."""
    if value is None and optional:
        return None
    if not (isinstance(value, list) and len(value) == 2):
        raise ValueError(f"{where} must be [lowest, highest]" + (" or null" if optional else "")
                         + f", got {value!r}.")
    low, high = numbers(value, where)
    if not low <= high:
        raise ValueError(f"{where} must be [lowest, highest] with lowest < highest, got "
                         f"{value!r}.")
    return low, high


def text(value: Any, where: str, *, optional: bool = False) -> str | None:
    """A string read from a file (``None`` allowed with ``optional``), else ValueError."""
    if value is None and optional:
        return None
    if not isinstance(value, str):
        raise ValueError(f"{where} must be a string, got {value!r}.")
    return value


def strings(value: Any, where: str) -> tuple[str, ...]:
    """A list of strings read from a file, else ValueError."""
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ValueError(f"{where} must be a list of strings.")
    return tuple(value)


def section(parent: Mapping, key: str, where: str) -> Mapping:
    """The object ``parent[key]``, else ValueError."""
    value = parent.get(key)
    if not isinstance(value, Mapping):
        raise ValueError(f"{where} lacks the object {key!r}.")
    return value


def mapping(data: Any, where: str) -> Mapping:
    """An object read from a file, else ValueError."""
    if not isinstance(data, Mapping):
        raise ValueError(f"{where} must be an object.")
    return data


def permutation_p_text(p: float | None, n_permutations: int | None) -> str:
    """A permutation p-value in words: ``p = 0.031``; ``p < 0.001`` at the floor.

    At the floor, p = 1/(N + 1), no permutation reached the observed statistic, and all that is
    known is that p is below 1/(N + 1); that bound is printed rounded up to two significant digits
    (so the statement stays true): ``p < 0.001`` for 1,000 permutations, ``p < 0.048`` for 20.
    ``–`` without a test.
    """
    if p is None or not n_permutations:
        return "–"
    bound = 1.0 / (n_permutations + 1)
    if p <= bound * (1 + 1e-9):
        unit = 10.0 ** (math.floor(math.log10(bound)) - 1)
        return f"p < {math.ceil(round(bound / unit, 9)) * unit:.2g}"
    return f"p = {p:.2g}" if p < 0.01 else f"p = {p:.3f}".rstrip("0").rstrip(".")


class Record:
    """``to_dict()`` of a record: its fields in order, as plain JSON values."""

    def to_dict(self) -> dict:
        return {key: plain(getattr(self, key)) for key in self.__dataclass_fields__}


# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CrossValidation(Record):
    """One cross-validated figure of an axis (:mod:`analysis.validation`).

    Attributes
    ----------
    by : str
        ``"walker"`` (leave-one-out) or ``"group"`` (leave-one-group-out).
    column : str or None
        The ``walkers.csv`` column of the groups.
    space : str
        ``"fixed"`` (the space of all walkers) or ``"refitted"`` (the space fitted again without the
        held-out walkers: fully out of sample).
    n_folds : int
    r, q2 : float or None
        Correlation of the held-out predictions with r, and 1 − PRESS / SS_tot.
    accuracy : float or None
        Classification accuracy, for a ±1 target.
    """

    by: str
    column: str | None
    space: str
    n_folds: int
    r: float | None
    q2: float | None
    accuracy: float | None = None

    @property
    def name(self) -> str:
        """``leave-one-out`` or ``leave-one-subject-out``."""
        return "leave-one-out" if self.by == "walker" else f"leave-one-{self.column}-out"

    @property
    def value(self) -> float | None:
        """The headline figure: accuracy for a ±1 target, else r."""
        return self.accuracy if self.accuracy is not None else self.r

    def text(self) -> str:
        """``83.8% correct`` or ``r = +0.62``."""
        value = self.value
        if value is None:
            return "–"
        return f"{100 * value:.1f}% correct" if self.accuracy is not None else f"r = {value:+.2f}"

    @classmethod
    def from_dict(cls, data: Any, where: str = "validation") -> CrossValidation:
        data = mapping(data, where)
        by = text(data.get("by"), f"{where} 'by'")
        space = text(data.get("space"), f"{where} 'space'")
        if by not in ("walker", "group") or space not in ("fixed", "refitted"):
            raise ValueError(f"{where} must have 'by' walker or group and 'space' fixed or "
                             f"refitted, got {by!r} and {space!r}.")
        return cls(by=by, column=text(data.get("column"), f"{where} 'column'", optional=True),
                   space=space,
                   n_folds=number(data.get("n_folds"), f"{where} 'n_folds'", integer=True),
                   r=number(data.get("r"), f"{where} 'r'", optional=True),
                   q2=number(data.get("q2"), f"{where} 'q2'", optional=True),
                   accuracy=number(data.get("accuracy"), f"{where} 'accuracy'", optional=True))


@dataclass(frozen=True)
class AxisMetrics(Record):
    """How well an axis predicts its target r (:func:`analysis.discriminant.make_axis`).

    Attributes
    ----------
    n_walkers, n_components : int
        Walkers with a value that the axis was fitted to; eigenwalker scores used.
    r2 : float
        R² of the least-squares fit.
    loo_r, loo_q2 : float or None
        Correlation of the leave-one-out predictions with r, and q² = 1 − PRESS / SS_tot (None when
        not defined).
    loo_accuracy : float or None
        Leave-one-out classification accuracy, for a ±1 target (sex); else None.
    permutation_p : float or None
        Permutation p-value of R² (None without permutations).
    permutation_statistic : str
    n_permutations, seed : int
    target_mean, target_sd : float
        Of r over the walkers used.
    target_change_per_sd : float
        Change of the predicted r for one population SD along the axis.
    excluded_walkers : tuple of str
        Walkers left out for lack of a value.
    walker_ids : tuple of str or None
        The walkers used, when recorded.
    validation : tuple of CrossValidation
        The cross-validated figures (leave-one-out and, with groups, leave-one-group-out; each in
        the fixed and in the refitted space). The first of the grouped ones, if any, else of the
        walker ones, is the axis's headline (:attr:`primary`).
    noise_ceiling : float or None
        For a rated axis: the largest correlation with the mean ratings that their reliability
        allows, √ICC(2,k) (see :mod:`analysis.ceiling`).
    ceiling_source : str or None
        How ``noise_ceiling`` was obtained.
    groups : str or None
        The ``walkers.csv`` column of the groups of grouped validation and permutations.
    """

    n_walkers: int | None = None
    n_components: int | None = None
    r2: float | None = None
    loo_r: float | None = None
    loo_q2: float | None = None
    loo_accuracy: float | None = None
    permutation_p: float | None = None
    permutation_statistic: str | None = None
    n_permutations: int | None = None
    seed: int | None = None
    target_mean: float | None = None
    target_sd: float | None = None
    target_change_per_sd: float | None = None
    excluded_walkers: tuple[str, ...] = ()
    walker_ids: tuple[str, ...] | None = None
    validation: tuple[CrossValidation, ...] = ()
    noise_ceiling: float | None = None
    ceiling_source: str | None = None
    groups: str | None = None

    _INTEGERS = ("n_walkers", "n_components", "n_permutations", "seed")
    _FLOATS = ("r2", "loo_r", "loo_q2", "loo_accuracy", "permutation_p", "target_mean",
               "target_sd", "target_change_per_sd")
    _WRITTEN_WHEN_SET = ("walker_ids", "validation", "noise_ceiling", "ceiling_source", "groups")

    @property
    def classifies(self) -> bool:
        """Whether the leave-one-out figure is a classification accuracy (a ±1 target)."""
        return self.loo_accuracy is not None

    @property
    def at_permutation_floor(self) -> bool:
        """Whether p is the smallest the permutations allow, 1 / (N + 1): "p < 1/(N+1)" is
        the honest statement then (no permutation reached the observed R²)."""
        if self.permutation_p is None or not self.n_permutations:
            return False
        return self.permutation_p <= (1 + 1e-9) / (self.n_permutations + 1)

    def p_text(self) -> str:
        """``p = 0.031``, or at the floor ``p < 0.001`` (see :func:`permutation_p_text`)."""
        return permutation_p_text(self.permutation_p, self.n_permutations)

    def cross_validation(self, by: str, space: str) -> CrossValidation | None:
        """The figure of one scheme (``by`` walker or group, ``space`` fixed or refitted)."""
        return next((v for v in self.validation if v.by == by and v.space == space), None)

    @property
    def primary_by(self) -> str:
        """``"group"`` when the axis was validated by group, else ``"walker"``."""
        return "group" if self.cross_validation("group", "fixed") is not None else "walker"

    @property
    def headline(self) -> CrossValidation | None:
        """The axis's headline figure: leave-one-group-out when validated by group, else
        leave-one-out, in the space of all walkers (the seed's scheme; the refitted space is shown
        beside it). None for metrics written before cross-validations were stored."""
        return self.cross_validation(self.primary_by, "fixed")

    @property
    def base_rate(self) -> float | None:
        """For a ±1 target (sex): the accuracy of always guessing the majority class, the chance
        level an accuracy is read against; None otherwise."""
        if not self.classifies or self.target_mean is None:
            return None
        return (1.0 + abs(self.target_mean)) / 2.0

    def headline_value(self) -> tuple[str, float | None]:
        """(name of the scheme, its value: accuracy for a ±1 target, else r)."""
        figure = self.headline
        if figure is not None:
            return figure.name, figure.value
        return "leave-one-out", self.loo_accuracy if self.classifies else self.loo_r

    def accuracy_text(self, accuracy: float | None) -> str:
        """``80.0% correct (majority 60.0%)``: an accuracy beside its base rate."""
        if accuracy is None:
            return "–"
        base = self.base_rate
        return f"{100 * accuracy:.1f}% correct" + (
            "" if base is None else f" (majority {100 * base:.1f}%)")

    def figure_text(self, figure: CrossValidation | None) -> str:
        """A cross-validated figure as printed: ``r = +0.65`` or ``80.0% correct (majority
        60.0%)``; ``–`` when missing."""
        if figure is None or figure.value is None:
            return "–"
        return self.accuracy_text(figure.accuracy) if figure.accuracy is not None else figure.text()

    def headline_text(self) -> str:
        """``leave-one-subject-out r = +0.65, p = 0.60``: the headline figure, named, with its
        permutation p-value (when tested)."""
        name, value = self.headline_value()
        if value is None:
            shown = "–"
        elif self.classifies:
            shown = self.accuracy_text(value)
        else:
            shown = f"r = {value:+.2f}"
        p = self.p_text()
        return f"{name} {shown}" + ("" if p == "–" else f", {p}")

    def weakness(self, alpha: float = 0.05) -> str | None:
        """Why the axis shows no reliable signal, or None: the permutation p-value at or above
        ``alpha``, or the headline figure at chance (an accuracy not above the majority base rate,
        an r not above 0)."""
        reasons = []
        if self.permutation_p is not None and self.n_permutations and self.permutation_p >= alpha:
            reasons.append(f"not significant ({self.p_text()}, not below {alpha:g})")
        name, value = self.headline_value()
        if value is not None:
            base = self.base_rate
            if self.classifies and base is not None and value <= base + 1e-12:
                reasons.append(f"{name} at chance ({100 * value:.1f}% correct, no better than "
                               f"always guessing the majority, {100 * base:.1f}%)")
            elif not self.classifies and value <= 0:
                reasons.append(f"{name} at chance (r = {value:+.2f}, not above 0)")
        return "; ".join(reasons) or None

    def weakness_label(self, alpha: float = 0.05) -> str | None:
        """The short mark of a :meth:`weakness`: ``"not significant"`` when the permutation p is
        at or above ``alpha``, else ``"at chance"`` (a significant fit whose cross-validated
        headline is at chance); None when the axis shows a signal."""
        if not self.weakness(alpha):
            return None
        p = self.permutation_p
        if p is not None and self.n_permutations and p >= alpha:
            return "not significant"
        return "at chance"

    def to_dict(self) -> dict:
        out = {}
        for key in self.__dataclass_fields__:
            value = getattr(self, key)
            if key in self._WRITTEN_WHEN_SET and (value is None or value == ()):
                continue
            out[key] = plain(value)
        return out

    @classmethod
    def from_dict(cls, data: Any, where: str = "metrics") -> AxisMetrics:
        data = mapping(data, where)
        values: dict[str, Any] = {}
        for key in cls._INTEGERS:
            values[key] = number(data.get(key), f"{where} {key!r}", optional=True, integer=True)
        for key in cls._FLOATS:
            values[key] = number(data.get(key), f"{where} {key!r}", optional=True)
        values["permutation_statistic"] = text(data.get("permutation_statistic"),
                                                f"{where} 'permutation_statistic'", optional=True)
        values["excluded_walkers"] = strings(data.get("excluded_walkers", []),
                                              f"{where} 'excluded_walkers'")
        if data.get("walker_ids") is not None:
            values["walker_ids"] = strings(data["walker_ids"], f"{where} 'walker_ids'")
        validation = data.get("validation", [])
        if not isinstance(validation, list):
            raise ValueError(f"{where} 'validation' must be a list.")
        values["validation"] = tuple(CrossValidation.from_dict(v, f"{where} validation[{i}]")
                                     for i, v in enumerate(validation))
        values["noise_ceiling"] = number(data.get("noise_ceiling"), f"{where} 'noise_ceiling'",
                                         optional=True)
        for key in ("ceiling_source", "groups"):
            values[key] = text(data.get(key), f"{where} {key!r}", optional=True)
        return cls(**values)


# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PredictionInterval(Record):
    """Offsets of a jackknife prediction interval (:func:`analysis.discriminant.jackknife_interval`):
    a new walker's interval is [prediction + low, prediction + high]."""

    method: str
    level: float
    low: float
    high: float
    ranks: tuple[int, int]
    n: int
    coverage: float
    rmse: float

    @classmethod
    def from_dict(cls, data: Any, where: str = "interval") -> PredictionInterval:
        data = mapping(data, where)
        ranks = data.get("ranks")
        if not (isinstance(ranks, list) and len(ranks) == 2):
            raise ValueError(f"{where} 'ranks' must be [low rank, high rank], got {ranks!r}.")
        return cls(method=text(data.get("method"), f"{where} 'method'"),
                   level=number(data.get("level"), f"{where} 'level'"),
                   low=number(data.get("low"), f"{where} 'low'"),
                   high=number(data.get("high"), f"{where} 'high'"),
                   ranks=tuple(number(r, f"{where} 'ranks'", integer=True) for r in ranks),
                   n=number(data.get("n"), f"{where} 'n'", integer=True, positive=True),
                   coverage=number(data.get("coverage"), f"{where} 'coverage'"),
                   rmse=number(data.get("rmse"), f"{where} 'rmse'"))


@dataclass(frozen=True)
class Calibration(Record):
    """Platt's logistic calibration of the sex axis (:func:`analysis.discriminant.platt_calibration`):
    P(male) = 1 / (1 + exp(−(a + b · value)))."""

    method: str
    input: str
    formula: str
    a: float
    b: float
    target_male: float
    target_female: float
    n_male: int
    n_female: int
    brier: float
    log_loss: float
    accuracy: float

    def to_dict(self) -> dict:
        return {"method": self.method, "input": self.input, "formula": self.formula, "a": self.a,
                "b": self.b, "targets": {"male": self.target_male, "female": self.target_female},
                "n_male": self.n_male, "n_female": self.n_female, "brier": self.brier,
                "log_loss": self.log_loss, "accuracy": self.accuracy}

    @classmethod
    def from_dict(cls, data: Any, where: str = "calibration") -> Calibration:
        data = mapping(data, where)
        targets = section(data, "targets", where)
        return cls(method=text(data.get("method"), f"{where} 'method'"),
                   input=text(data.get("input"), f"{where} 'input'"),
                   formula=text(data.get("formula"), f"{where} 'formula'"),
                   a=number(data.get("a"), f"{where} 'a'"), b=number(data.get("b"), f"{where} 'b'"),
                   target_male=number(targets.get("male"), f"{where} targets 'male'"),
                   target_female=number(targets.get("female"), f"{where} targets 'female'"),
                   n_male=number(data.get("n_male"), f"{where} 'n_male'", integer=True),
                   n_female=number(data.get("n_female"), f"{where} 'n_female'", integer=True),
                   brier=number(data.get("brier"), f"{where} 'brier'"),
                   log_loss=number(data.get("log_loss"), f"{where} 'log_loss'"),
                   accuracy=number(data.get("accuracy"), f"{where} 'accuracy'"))


@dataclass(frozen=True)
class PredictionEntry(Record):
    """What predicting new walkers needs of an axis beyond c and the intercept (the ``prediction``
    entry of an axis; see :mod:`analysis.discriminant`).

    Attributes
    ----------
    value : str
        What the predicted value is, in words.
    score_range : (float, float)
        Lowest and highest training walker along the axis, in population SDs.
    value_range : (float, float) or None
        The range predictions are clipped to (a rated scale's [1, n_buttons]); None for none.
    interval : PredictionInterval or None
        For a continuous r.
    calibration : Calibration or None
        For sex.
    """

    value: str
    score_range: tuple[float, float]
    value_range: tuple[float, float] | None = None
    interval: PredictionInterval | None = None
    calibration: Calibration | None = None

    def to_dict(self) -> dict:
        return {"value": self.value, "score_range": plain(self.score_range),
                "value_range": plain(self.value_range),
                "interval": None if self.interval is None else self.interval.to_dict(),
                "calibration": None if self.calibration is None else self.calibration.to_dict()}

    @classmethod
    def from_dict(cls, data: Any, where: str = "'prediction'") -> PredictionEntry:
        data = mapping(data, where)
        value_range = _pair(data.get("value_range"), f"{where} 'value_range'", optional=True)
        if value_range is not None and not value_range[0] < value_range[1]:
            raise ValueError(f"{where} 'value_range' must be [lowest, highest] with lowest < "
                             f"highest, got {data['value_range']!r}.")
        calibration, interval = data.get("calibration"), data.get("interval")
        if not isinstance(calibration, Mapping) and not isinstance(interval, Mapping):
            raise ValueError(f"{where} needs a 'calibration' (sex) or an 'interval' object.")
        return cls(value=text(data.get("value", ""), f"{where} 'value'"),
                   score_range=_pair(data.get("score_range"), f"{where} 'score_range'"),
                   value_range=value_range,
                   interval=(PredictionInterval.from_dict(interval, f"{where} interval")
                             if isinstance(interval, Mapping) else None),
                   calibration=(Calibration.from_dict(calibration, f"{where} calibration")
                                if isinstance(calibration, Mapping) else None))
