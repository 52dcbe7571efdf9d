"""Session settings: the documented defaults in ``default_settings.toml``, overridden by a user file.

Every number of the procedure (Troje 2002) is a setting. A user's TOML file lists only what it
changes; unknown sections or keys and out-of-range values are refused with a :class:`SettingsError`
that names the file and the key, e.g.::

    my.toml: Invalid value for the 'timing.stimulus_s' parameter. Allowed range is (0, 600], but got -1.

Use :func:`load_settings`; the result is a frozen :class:`Settings` with one dataclass per section
(``settings.timing.stimulus_s``). :meth:`Settings.as_dict` gives the plain values for the sidecar.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stimuli.checks import check_number, check_option
from stimuli.files import read_text

DEFAULT_SETTINGS_PATH = Path(__file__).with_name("default_settings.toml")
COLOUR_PATTERN = re.compile(r"^#[0-9a-fA-F]{6}$")
DEG_PER_CM_AT_1CM = 180.0 / math.pi  # PsychoPy's 'deg' units: cm / (distance * pi / 180)


class SettingsError(ValueError):
    """A settings file is invalid; the message names the file and the key."""


# --------------------------------------------------------------------------------------------
# Checkers: each takes the dotted key and the value, returns the value or raises ValueError.

def _number(low=None, high=None, *, integer=False, low_inclusive=True, high_inclusive=True,
            allow_inf=False) -> Callable[[str, Any], Any]:
    def check(name, value):
        if allow_inf and isinstance(value, float) and value == math.inf:
            return value
        result = check_number(name, value, low=low, high=high, integer=integer,
                              low_inclusive=low_inclusive, high_inclusive=high_inclusive)
        return result if integer else float(result)
    return check


def _option(*allowed) -> Callable[[str, Any], Any]:
    return lambda name, value: check_option(name, value, allowed)


def _boolean(name, value):
    if not isinstance(value, bool):
        raise TypeError(f"The {name!r} parameter must be true or false, but got {value!r}.")
    return value


def _text(name, value):
    if not isinstance(value, str) or not value.strip():
        raise TypeError(f"The {name!r} parameter must be a non-empty string, but got {value!r}.")
    return value


def _colour(name, value):
    if not isinstance(value, str) or not COLOUR_PATTERN.match(value):
        raise ValueError(f"Invalid value for the {name!r} parameter. A colour is written "
                         f"'#rrggbb' (e.g. '#ffffff'), but got {value!r}.")
    return value.lower()


def _pixels(name, value):
    if (not isinstance(value, list) or len(value) != 2
            or any(isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 16384
                   for v in value)):
        raise ValueError(f"Invalid value for the {name!r} parameter. Give [width, height] in "
                         f"whole pixels from 1 to 16384, but got {value!r}.")
    return tuple(value)


def _viewpoints(name, value):
    if (not isinstance(value, list) or not value
            or any(isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < 360
                   for v in value) or len(set(value)) != len(value)):
        raise ValueError(f"Invalid value for the {name!r} parameter. Give distinct whole azimuths "
                         f"from 0 to 359 degrees, e.g. [0, 30, 90], but got {value!r}.")
    return tuple(value)


def setting(check: Callable[[str, Any], Any]):
    """A dataclass field whose value comes from the TOML file and is checked by ``check``."""
    return field(metadata={"check": check})


# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Timing:
    stimulus_s: float = setting(_number(0, 600, low_inclusive=False))
    blank_s: float = setting(_number(0, 600))
    response_timeout_s: float = setting(_number(0, 86400, low_inclusive=False, allow_inf=True))
    pacing: str = setting(_option("auto", "clock", "vsync"))
    rush: bool = setting(_boolean)

    def least_duration(self, n_trials: int) -> str:
        """How long ``n_trials`` trials take at least: n × (stimulus_s + blank_s), the time of an
        observer who answers while every walker is shown, as text ("2 h 13 min", "48 s")."""
        seconds = int(n_trials * (self.stimulus_s + self.blank_s) + 0.5)  # halves up, as in JS
        if seconds < 60:
            return f"{seconds} s"
        minutes = int(seconds / 60 + 0.5)
        return f"{minutes} min" if minutes < 60 else f"{minutes // 60} h {minutes % 60} min"


@dataclass(frozen=True)
class Design:
    viewpoints_deg: tuple[int, ...] = setting(_viewpoints)


@dataclass(frozen=True)
class Stimulus:
    height_deg: float = setting(_number(0.1, 60))
    scale_each_walker: bool = setting(_boolean)
    elevation_deg: float = setting(_number(-80, 80))
    dot_size_deg: float = setting(_number(0.01, 5))


@dataclass(frozen=True)
class Buttons:
    n_buttons: int = setting(_number(2, 12, integer=True))
    width_deg: float = setting(_number(0.1, 30))
    height_deg: float = setting(_number(0.1, 30))
    gap_deg: float = setting(_number(0, 30))
    y_deg: float = setting(_number(-60, 60))
    label_height_deg: float = setting(_number(0.05, 10))


@dataclass(frozen=True)
class Colours:
    background: str = setting(_colour)
    dots: str = setting(_colour)
    button: str = setting(_colour)
    button_chosen: str = setting(_colour)
    button_line: str = setting(_colour)
    text: str = setting(_colour)


@dataclass(frozen=True)
class Monitor:
    name: str = setting(_text)
    distance_cm: float = setting(_number(10, 1000))
    width_cm: float = setting(_number(1, 1000))
    resolution_px: tuple[int, int] = setting(_pixels)
    refresh_hz: float = setting(_number(20, 1000))


@dataclass(frozen=True)
class Screen:
    index: int = setting(_number(0, 16, integer=True))
    full_screen: bool = setting(_boolean)
    window_size_px: tuple[int, int] = setting(_pixels)


@dataclass(frozen=True)
class Online:
    size: str = setting(_option("chinrest", "px_per_deg"))
    px_per_deg: float = setting(_number(1, 1000))
    blindspot_reps: int = setting(_number(1, 20, integer=True))


@dataclass(frozen=True)
class SimulatedObserverSettings:
    trait: str = setting(_text)
    bias: float = setting(_number(-10, 10))
    bias_sd: float = setting(_number(0, 10))
    noise_sd: float = setting(_number(0, 10))
    points_per_sd: float = setting(_number(0, 100))
    rt_median_s: float = setting(_number(0.01, 600))
    rt_sigma: float = setting(_number(0, 5))
    rt_min_s: float = setting(_number(0, 600))
    change_probability: float = setting(_number(0, 1))


@dataclass(frozen=True)
class Settings:
    """All settings of a session; see ``default_settings.toml`` for what each key means."""

    timing: Timing
    design: Design
    stimulus: Stimulus
    buttons: Buttons
    colours: Colours
    monitor: Monitor
    screen: Screen
    simulated_observer: SimulatedObserverSettings
    online: Online
    source: str = "defaults"
    given: frozenset[str] = frozenset()
    """The dotted keys that the settings file set (the others are defaults)."""

    def as_dict(self) -> dict[str, dict[str, Any]]:
        """The values by section, as TOML would hold them (lists for pairs, inf as a string)."""
        out: dict[str, dict[str, Any]] = {}
        for section in SECTIONS:
            values = dataclasses.asdict(getattr(self, section))
            out[section] = {k: (list(v) if isinstance(v, tuple) else
                                "inf" if v == math.inf else v) for k, v in values.items()}
        return out

    def degrees_per_cm(self) -> float:
        """PsychoPy's 'deg' units: visual degrees per centimetre on the screen."""
        return DEG_PER_CM_AT_1CM / self.monitor.distance_cm

    def window_size_deg(self) -> tuple[float, float]:
        """Width and height of the window in degrees (the full screen, or the window's size)."""
        pixels = (self.monitor.resolution_px if self.screen.full_screen
                  else self.screen.window_size_px)
        cm_per_px = self.monitor.width_cm / self.monitor.resolution_px[0]
        return (pixels[0] * cm_per_px * self.degrees_per_cm(),
                pixels[1] * cm_per_px * self.degrees_per_cm())


SECTIONS: dict[str, type] = {"timing": Timing, "design": Design, "stimulus": Stimulus,
                             "buttons": Buttons, "colours": Colours, "monitor": Monitor,
                             "screen": Screen,
                             "simulated_observer": SimulatedObserverSettings,
                             "online": Online}


def _read_toml(path: Path) -> dict:
    try:
        return tomllib.loads(read_text(path))
    except FileNotFoundError:
        raise SettingsError(f"{path}: settings file not found.") from None
    except OSError as err:
        raise SettingsError(f"{path}: cannot be read as a settings file ({err.strerror}).") from None
    except UnicodeDecodeError as err:
        raise SettingsError(f"{path}: not a valid TOML file (not UTF-8 text: {err.reason} at "
                            f"byte {err.start}).") from None
    except tomllib.TOMLDecodeError as err:
        raise SettingsError(f"{path}: not a valid TOML file ({err}).") from None


def _merge(base: dict, override: dict, source: Path | str) -> dict:
    merged = {name: dict(values) for name, values in base.items()}
    for section, values in override.items():
        if section not in SECTIONS:
            raise SettingsError(f"{source}: unknown section [{section}]; the sections are "
                                f"{', '.join(f'[{s}]' for s in SECTIONS)}.")
        if not isinstance(values, dict):
            raise SettingsError(f"{source}: '{section}' must be a section [{section}], not a "
                                "single value.")
        known = [f.name for f in dataclasses.fields(SECTIONS[section])]
        for key, value in values.items():
            if key not in known:
                raise SettingsError(f"{source}: unknown setting '{section}.{key}'; the settings "
                                    f"of [{section}] are {', '.join(known)}.")
            merged.setdefault(section, {})[key] = value
    return merged


def _build(values: dict, source: Path | str, keys_given: frozenset[str] = frozenset()) -> Settings:
    sections = {}
    for section, cls in SECTIONS.items():
        given = values.get(section, {})
        kwargs = {}
        for f in dataclasses.fields(cls):
            name = f"{section}.{f.name}"
            if f.name not in given:
                raise SettingsError(f"{source}: the setting '{name}' is missing.")
            try:
                kwargs[f.name] = f.metadata["check"](name, given[f.name])
            except (TypeError, ValueError) as err:
                raise SettingsError(f"{source}: {err}") from None
        sections[section] = cls(**kwargs)
    settings = Settings(**sections, source=str(source), given=keys_given)
    _check_consistency(settings, source)
    return settings


def _check_consistency(s: Settings, source: Path | str) -> None:
    """Checks between keys: timeout after the display, buttons on screen and above the walker."""
    if s.timing.response_timeout_s < s.timing.stimulus_s:
        raise SettingsError(f"{source}: 'timing.response_timeout_s' ({s.timing.response_timeout_s:g}"
                            f" s) must not be shorter than 'timing.stimulus_s' "
                            f"({s.timing.stimulus_s:g} s).")
    b = s.buttons
    width, height = s.window_size_deg()
    row = b.n_buttons * b.width_deg + (b.n_buttons - 1) * b.gap_deg
    if row > width:
        raise SettingsError(f"{source}: the row of {b.n_buttons} buttons is {row:.1f}° wide "
                            f"('buttons.width_deg', 'buttons.gap_deg') but the window is only "
                            f"{width:.1f}° wide.")
    if b.y_deg + b.height_deg / 2 > height / 2:
        raise SettingsError(f"{source}: the buttons reach {b.y_deg + b.height_deg / 2:.1f}° above "
                            f"the centre ('buttons.y_deg') but the window's top edge is at "
                            f"{height / 2:.1f}°.")
    if s.stimulus.height_deg / 2 + s.stimulus.dot_size_deg > height / 2:
        raise SettingsError(f"{source}: the walker ('stimulus.height_deg') does not fit in the "
                            f"window's height of {height:.1f}°.")
    walker_top = s.stimulus.height_deg / 2 + s.stimulus.dot_size_deg
    if b.y_deg - b.height_deg / 2 < walker_top:
        raise SettingsError(f"{source}: the buttons ('buttons.y_deg' = {b.y_deg:g}) overlap the "
                            f"walker, whose top reaches {walker_top:.2f}° above the centre.")


def load_settings(path: Path | str | None = None) -> Settings:
    """The default settings, overridden by the TOML file at ``path`` if given.

    Raises
    ------
    SettingsError
        On a missing or malformed file, an unknown section or key, or an invalid value.
    """
    defaults = _read_toml(DEFAULT_SETTINGS_PATH)
    if path is None:
        return _build(defaults, DEFAULT_SETTINGS_PATH.name)
    path = Path(path)
    user = _read_toml(path)
    merged = _merge(defaults, user, path)
    given = frozenset(f"{section}.{key}" for section, values in user.items() for key in values)
    return _build(merged, path, given)


def replace_settings(settings: Settings, *, where: str | None = None,
                     **sections: dict[str, Any]) -> Settings:
    """A copy of ``settings`` with some keys changed, checked like a file; e.g.
    ``replace_settings(s, timing={"stimulus_s": 1.0})``.

    ``where`` names the new values' origin in error messages (e.g. a monitor profile); the copy
    then keeps the original's :attr:`Settings.source`. Without it, errors and the copy's source
    say ``'replace_settings()'``. :attr:`Settings.given` is kept.
    """
    values = settings.as_dict()
    values = {k: {kk: (math.inf if vv == "inf" else vv) for kk, vv in v.items()}
              for k, v in values.items()}
    built = _build(_merge(values, sections, where or "replace_settings()"),
                   where or "replace_settings()", settings.given)
    return dataclasses.replace(built, source=settings.source) if where else built


MACHINE_SETTINGS = ("monitor", "screen", "timing.pacing", "timing.rush", "online")
"""Settings that describe the computer, not the procedure: the monitor's calibration and the screen
(sizes are set in degrees of visual angle, so the observer sees the same on another monitor), how
frames are paced, the process priority, and how the online study measures the observer's screen.
A session may resume with other values of these."""

SIMULATION_SETTINGS = ("simulated_observer",)
"""Settings that define the procedure only when a simulated observer answers."""


def _matches(key: str, prefixes: tuple[str, ...]) -> bool:
    return any(key == p or key.startswith(p + ".") for p in prefixes)


def setting_differences(recorded: dict, current: dict) -> list[tuple[str, Any, Any]]:
    """The settings whose values differ, as ``(dotted key, recorded, current)`` in file order.

    Both arguments are :meth:`Settings.as_dict` documents (e.g. one read back from a sidecar). A
    key that ``recorded`` does not hold (a sidecar written before the setting existed) is skipped.
    """
    out = []
    for section, values in current.items():
        before = recorded.get(section)
        if not isinstance(before, dict):
            continue
        for key, value in values.items():
            if key in before and before[key] != value:
                out.append((f"{section}.{key}", before[key], value))
    return out


def defines_procedure(key: str, simulated: bool) -> bool:
    """Whether the setting ``key`` (dotted) changes what is shown or how it is answered (see
    ``MACHINE_SETTINGS``); the simulated observer's settings count only when ``simulated``."""
    if _matches(key, MACHINE_SETTINGS):
        return False
    return simulated or not _matches(key, SIMULATION_SETTINGS)


def show_value(value: Any) -> str:
    """A setting's value as it would be written in a TOML file."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str) and value != "inf":
        return f'"{value}"'
    return str(value)


def hex_to_rgb(colour: str) -> tuple[float, float, float]:
    """'#rrggbb' to PsychoPy's rgb colour space (-1 … 1 per channel)."""
    return tuple(int(colour[i:i + 2], 16) / 255.0 * 2.0 - 1.0 for i in (1, 3, 5))
