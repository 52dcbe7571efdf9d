"""PsychoPy Monitor Center profiles: ``experiment run --monitor NAME``.

A lab that calibrates its screen in PsychoPy's Monitor Center has a saved profile (in PsychoPy's
user folder, ``~/.psychopy3/monitors/NAME.json``) with the screen's width, the viewing distance and
its size in pixels, and often a gamma calibration. With ``--monitor NAME`` the run uses that profile:
its width, distance and pixels replace the settings' ``[monitor]`` defaults, ``monitor.name``
becomes NAME (so the window opens with the profile and its calibration), and the values used are
written to every session's sidecar with the other settings.

A settings file that sets one of those keys itself and disagrees with the profile is refused, with
both values named: which of the two describes the screen is the experimenter's decision, and a
wrong distance or width makes every size in degrees wrong.

PsychoPy is imported only when a profile is read.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

from .extras import install_hint
from .settings import Settings, SettingsError, replace_settings

logger = logging.getLogger(__name__)

PROFILE_KEYS = (("width_cm", "width", "cm"), ("distance_cm", "distance", "cm"),
                ("resolution_px", "size in pixels", ""))
"""Settings keys of ``[monitor]`` that a profile sets, with their words in messages."""


class MonitorProfileError(ValueError):
    """A profile is missing, incomplete, or disagrees with the settings file."""


@dataclass(frozen=True)
class MonitorProfile:
    """The values of a saved Monitor Center profile that the run uses (None: not in the
    profile)."""

    name: str
    path: Path
    width_cm: float | None
    distance_cm: float | None
    resolution_px: tuple[int, int] | None


def read_monitor_profile(name: str) -> MonitorProfile:
    """Read the saved Monitor Center profile ``name``.

    Raises
    ------
    MonitorProfileError
        If PsychoPy is not installed, has no saved profile of that name (the message lists the
        saved ones), or cannot read its file.
    """
    try:
        from psychopy import monitors  # a profile lives in PsychoPy's user folder
    except ImportError:
        raise MonitorProfileError(
            f"--monitor {name!r}: PsychoPy's Monitor Center profiles need PsychoPy, which is not "
            f"installed. {install_hint()}; or describe the screen in the settings file's [monitor] "
            "section instead.") from None

    saved = sorted(monitors.getAllMonitors())
    folder = Path(monitors.calibTools.monitorFolder)
    if name not in saved:
        listed = ", ".join(repr(n) for n in saved) if saved else "none"
        raise MonitorProfileError(
            f"--monitor {name!r}: PsychoPy's Monitor Center has no saved monitor of that name "
            f"(in {folder}; saved: {listed}). Save the monitor in the Monitor Center first, or "
            "describe the screen in the settings file's [monitor] section instead.")
    path = folder / f"{name}.json"
    try:  # PsychoPy reads the file; a damaged one raises whatever its parsing meets
        monitor = monitors.Monitor(name, autoLog=False)
        pixels = monitor.getSizePix()
        return MonitorProfile(name, path, monitor.getWidth(), monitor.getDistance(),
                              tuple(int(v) for v in pixels) if pixels is not None else None)
    except (ValueError, LookupError, TypeError, AttributeError) as err:
        raise MonitorProfileError(
            f"PsychoPy cannot read the saved monitor {name!r} ({path}: {type(err).__name__}: "
            f"{err}). Save the monitor again in the Monitor Center, or move the damaged file "
            "away.") from None


def _show(value) -> str:
    return f"{value[0]}×{value[1]}" if isinstance(value, (tuple, list)) else f"{value:g}"


def apply_monitor_profile(settings: Settings, profile: MonitorProfile) -> tuple[Settings, str]:
    """The settings with the profile's monitor, and a line that says what was used.

    Raises
    ------
    MonitorProfileError
        If the settings file sets a key the profile disagrees with, or the profile lacks one of
        them and the settings file does not set it either, or a profile value is out of range.
    """
    current = settings.monitor
    changes: dict = {"name": profile.name}
    replaced = []
    for key, words, unit in PROFILE_KEYS:
        value = getattr(profile, key)
        mine = getattr(current, key)
        if value is None:
            if f"monitor.{key}" not in settings.given:
                raise MonitorProfileError(
                    f"--monitor {profile.name!r}: the profile ({profile.path}) has no {words}, and "
                    f"the settings give only the default 'monitor.{key}' = {_show(mine)}; set it "
                    "in the Monitor Center or in the settings file.")
            continue
        if f"monitor.{key}" in settings.given:
            if _show(value) != _show(mine):
                raise MonitorProfileError(
                    f"--monitor {profile.name!r}: the profile ({profile.path}) says {words} "
                    f"{_show(value)}{unit and ' ' + unit}, but {settings.source} sets "
                    f"'monitor.{key}' = {_show(mine)}. Which one is right is for you to say: "
                    f"remove 'monitor.{key}' from the settings file to use the profile, or "
                    f"correct the profile in the Monitor Center. Nothing was run.")
            continue
        changes[key] = list(value) if isinstance(value, tuple) else float(value)
        if _show(value) != _show(mine):
            replaced.append(f"{words} {_show(value)}{unit and ' ' + unit} (default "
                            f"{_show(mine)})")
    try:
        result = replace_settings(settings, where=f"--monitor {profile.name!r} ({profile.path})",
                                  monitor=changes)
    except SettingsError as err:
        raise MonitorProfileError(str(err)) from None
    m = result.monitor
    line = (f"Monitor {profile.name!r} from PsychoPy's Monitor Center: width {m.width_cm:g} cm, "
            f"distance {m.distance_cm:g} cm, {_show(m.resolution_px)} pixels")
    if replaced:
        line += f"; it replaces the settings' defaults: {', '.join(replaced)}"
    logger.info(line)
    return result, line + "."
