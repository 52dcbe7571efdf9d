"""Settings: the documented defaults, overrides, and a message naming the key for every error."""

from __future__ import annotations

import math
import re
import tomllib

import pytest

from experiment.settings import (
    DEFAULT_SETTINGS_PATH,
    SECTIONS,
    SettingsError,
    hex_to_rgb,
    load_settings,
    replace_settings,
)


def test_defaults_are_the_procedure_of_the_paper():
    s = load_settings()
    assert s.timing.stimulus_s == 7.0 and s.timing.blank_s == 3.0
    assert s.timing.response_timeout_s == math.inf and s.timing.pacing == "auto"
    assert s.design.viewpoints_deg == (0, 30, 90)
    assert s.stimulus.height_deg == 5.0 and s.buttons.n_buttons == 6
    assert s.colours.background == "#000000" and s.colours.dots == "#ffffff"
    assert s.monitor.refresh_hz == 60.0 and s.simulated_observer.trait == "latent"


def test_default_file_documents_every_key():
    document = tomllib.loads(DEFAULT_SETTINGS_PATH.read_text())
    text = DEFAULT_SETTINGS_PATH.read_text()
    for section, cls in SECTIONS.items():
        assert set(document[section]) == set(cls.__dataclass_fields__)
        lines = text.split(f"\n[{section}]\n")[1].split("\n[")[0].splitlines()
        for key in document[section]:
            line = next(li for li in lines if li.startswith(f"{key} "))
            assert "#" in line, f"{section}.{key} has no comment"


def test_default_file_cites_the_paper_not_a_developer_document():
    text = DEFAULT_SETTINGS_PATH.read_text()
    assert "SPEC" not in text
    assert text.startswith("# Default settings of a rating session: the procedure of Troje (2002)")


def test_a_file_overrides_only_its_keys(tmp_path):
    path = tmp_path / "lab.toml"
    path.write_text('[timing]\nstimulus_s = 2.5\n[monitor]\ndistance_cm = 70\n'
                    '[colours]\ndots = "#FFEE00"\n')
    s = load_settings(path)
    assert s.timing.stimulus_s == 2.5 and s.timing.blank_s == 3.0
    assert s.monitor.distance_cm == 70.0 and isinstance(s.monitor.distance_cm, float)
    assert s.colours.dots == "#ffee00"
    assert s.source == str(path)


def test_as_dict_round_trips_through_replace():
    s = load_settings()
    assert replace_settings(s).as_dict() == s.as_dict()
    assert s.as_dict()["timing"]["response_timeout_s"] == "inf"
    changed = replace_settings(s, timing={"stimulus_s": 1.0})
    assert changed.timing.stimulus_s == 1.0 and changed.buttons == s.buttons


def test_degrees_of_the_window():
    s = replace_settings(load_settings(), monitor={"distance_cm": 57.0, "width_cm": 40.0,
                                                   "resolution_px": [1000, 800]},
                         screen={"full_screen": False, "window_size_px": [800, 600]})
    width, height = s.window_size_deg()
    assert width == pytest.approx(32.0 * 180 / math.pi / 57.0)
    assert height == pytest.approx(24.0 * 180 / math.pi / 57.0)


def test_hex_to_rgb():
    assert hex_to_rgb("#000000") == (-1.0, -1.0, -1.0)
    assert hex_to_rgb("#ffffff") == (1.0, 1.0, 1.0)


@pytest.mark.parametrize("text, message", [
    ("[timings]\nstimulus_s = 1\n", "unknown section [timings]; the sections are [timing]"),
    ("[timing]\nstimlus_s = 1\n",
     "unknown setting 'timing.stimlus_s'; the settings of [timing] are stimulus_s, blank_s"),
    ("timing = 3\n", "'timing' must be a section [timing], not a single value"),
    ("[timing]\nstimulus_s = 0\n",
     "Invalid value for the 'timing.stimulus_s' parameter. Allowed range is (0, 600], but got 0"),
    ("[timing]\nstimulus_s = -1.5\n", "'timing.stimulus_s' parameter. Allowed range is (0, 600]"),
    ('[timing]\nstimulus_s = "7"\n', "The 'timing.stimulus_s' parameter must be a number, but "
                                     "got '7'"),
    ("[timing]\nstimulus_s = inf\n", "The 'timing.stimulus_s' parameter must be finite"),
    ("[timing]\nblank_s = -1\n", "'timing.blank_s' parameter. Allowed range is [0, 600]"),
    ("[timing]\nresponse_timeout_s = 0\n", "'timing.response_timeout_s' parameter. Allowed range"),
    ("[timing]\nresponse_timeout_s = 5\n",
     "'timing.response_timeout_s' (5 s) must not be shorter than 'timing.stimulus_s' (7 s)"),
    ('[timing]\npacing = "fast"\n', "'timing.pacing' parameter. Allowed values are 'auto', "
                                    "'clock' and 'vsync', but got 'fast'"),
    ('[timing]\nrush = "yes"\n', "The 'timing.rush' parameter must be true or false"),
    ("[design]\nviewpoints_deg = [0, 30, 30]\n", "'design.viewpoints_deg' parameter. Give "
                                                 "distinct whole azimuths"),
    ("[design]\nviewpoints_deg = [0, 22.5]\n", "'design.viewpoints_deg' parameter"),
    ("[design]\nviewpoints_deg = []\n", "'design.viewpoints_deg' parameter"),
    ("[design]\nviewpoints_deg = [360]\n", "'design.viewpoints_deg' parameter"),
    ("[stimulus]\nheight_deg = 0\n", "'stimulus.height_deg' parameter. Allowed range is "
                                     "[0.1, 60]"),
    ("[stimulus]\nheight_deg = 40\n", "the walker ('stimulus.height_deg') does not fit"),
    ('[stimulus]\nscale_each_walker = "yes"\n', "The 'stimulus.scale_each_walker' parameter "
                                                "must be true or false"),
    ("[stimulus]\nelevation_deg = 90\n", "'stimulus.elevation_deg' parameter. Allowed range is "
                                         "[-80, 80]"),
    ("[stimulus]\ndot_size_deg = 0\n", "'stimulus.dot_size_deg' parameter"),
    ("[buttons]\nn_buttons = 6.5\n", "The 'buttons.n_buttons' parameter must be a whole number"),
    ("[buttons]\nn_buttons = 1\n", "'buttons.n_buttons' parameter. Allowed range is [2, 12]"),
    ("[buttons]\nn_buttons = true\n", "The 'buttons.n_buttons' parameter must be a whole number"),
    ("[buttons]\nwidth_deg = 9\n", "the row of 6 buttons is 56.5° wide ('buttons.width_deg', "
                                   "'buttons.gap_deg') but the window is only 53.3° wide"),
    ("[buttons]\ny_deg = 2\n", "the buttons ('buttons.y_deg' = 2) overlap the walker"),
    ("[buttons]\ny_deg = 14.5\n", "the buttons reach 15.2° above the centre ('buttons.y_deg') "
                                  "but the window's top edge is at 15.0°"),
    ("[buttons]\nheight_deg = 0\n", "'buttons.height_deg' parameter"),
    ("[buttons]\ngap_deg = -1\n", "'buttons.gap_deg' parameter"),
    ("[buttons]\nlabel_height_deg = 0\n", "'buttons.label_height_deg' parameter"),
    ('[colours]\ndots = "white"\n', "Invalid value for the 'colours.dots' parameter. A colour "
                                    "is written '#rrggbb'"),
    ('[colours]\nbackground = "#00000"\n', "'colours.background' parameter. A colour"),
    ('[colours]\nbutton = "#gggggg"\n', "'colours.button' parameter"),
    ('[colours]\nbutton_chosen = 1\n', "'colours.button_chosen' parameter"),
    ('[colours]\nbutton_line = ""\n', "'colours.button_line' parameter"),
    ('[colours]\ntext = "#fff"\n', "'colours.text' parameter"),
    ('[monitor]\nname = ""\n', "The 'monitor.name' parameter must be a non-empty string"),
    ("[monitor]\ndistance_cm = 5\n", "'monitor.distance_cm' parameter. Allowed range is "
                                     "[10, 1000]"),
    ("[monitor]\nwidth_cm = 0\n", "'monitor.width_cm' parameter"),
    ("[monitor]\nresolution_px = [1920]\n", "Invalid value for the 'monitor.resolution_px' "
                                            "parameter. Give [width, height] in whole pixels"),
    ("[monitor]\nresolution_px = [1920.0, 1080]\n", "'monitor.resolution_px' parameter"),
    ("[monitor]\nresolution_px = [0, 1080]\n", "'monitor.resolution_px' parameter"),
    ("[monitor]\nrefresh_hz = 10\n", "'monitor.refresh_hz' parameter. Allowed range is "
                                     "[20, 1000]"),
    ("[screen]\nindex = -1\n", "'screen.index' parameter. Allowed range is [0, 16]"),
    ("[screen]\nfull_screen = 1\n", "The 'screen.full_screen' parameter must be true or false"),
    ('[screen]\nwindow_size_px = "big"\n', "'screen.window_size_px' parameter"),
    ("[simulated_observer]\ntrait = 3\n", "The 'simulated_observer.trait' parameter must be a "
                                          "non-empty string"),
    ("[simulated_observer]\nbias = 11\n", "'simulated_observer.bias' parameter"),
    ("[simulated_observer]\nbias_sd = -1\n", "'simulated_observer.bias_sd' parameter"),
    ("[simulated_observer]\nnoise_sd = -0.1\n", "'simulated_observer.noise_sd' parameter"),
    ("[simulated_observer]\npoints_per_sd = -1\n", "'simulated_observer.points_per_sd'"),
    ("[simulated_observer]\nrt_median_s = 0\n", "'simulated_observer.rt_median_s' parameter"),
    ("[simulated_observer]\nrt_sigma = 6\n", "'simulated_observer.rt_sigma' parameter"),
    ("[simulated_observer]\nrt_min_s = -1\n", "'simulated_observer.rt_min_s' parameter"),
    ("[simulated_observer]\nchange_probability = 1.5\n",
     "'simulated_observer.change_probability' parameter. Allowed range is [0, 1]"),
    ('[online]\nsize = "ruler"\n', "'online.size' parameter. Allowed values are"),
    ("[online]\npx_per_deg = 0\n", "'online.px_per_deg' parameter. Allowed range is [1, 1000]"),
    ("[online]\nblindspot_reps = 2.5\n", "'online.blindspot_reps' parameter"),
    ("[timing\n", "not a valid TOML file"),
])
def test_settings_errors_name_the_file_and_key(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(SettingsError, match=re.escape(message)) as info:
        load_settings(path)
    assert str(info.value).startswith(f"{path}: ")


def test_missing_settings_file(tmp_path):
    with pytest.raises(SettingsError, match=re.escape(f"{tmp_path / 'x.toml'}: settings file "
                                                      "not found")):
        load_settings(tmp_path / "x.toml")


def test_unreadable_settings_files_name_the_path(tmp_path):
    with pytest.raises(SettingsError, match=re.escape(f"{tmp_path}: cannot be read as a settings "
                                                      "file (Is a directory).")):
        load_settings(tmp_path)
    binary = tmp_path / "b.toml"
    binary.write_bytes(b"[timing]\nstimulus_s = 1\n\xff\xfe\n")
    with pytest.raises(SettingsError, match=re.escape(f"{binary}: not a valid TOML file (not UTF-8 "
                                                      "text: invalid start byte at byte 24).")):
        load_settings(binary)


def test_every_setting_has_an_error_test():
    """Each key of the default file appears in the table of error cases above."""
    source = open(__file__, encoding="utf-8").read()
    for section, cls in SECTIONS.items():
        for key in cls.__dataclass_fields__:
            assert f"'{section}.{key}'" in source, f"no error test for {section}.{key}"


def test_the_settings_command_writes_the_documented_defaults(tmp_path, capsys):
    """`eigenwalkers settings --out lab.toml` gives a pip install the file README step 3 copies."""
    from eigenwalkers.cli import main as eigenwalkers_main
    from experiment.settings import DEFAULT_SETTINGS_PATH

    out = tmp_path / "lab.toml"
    assert eigenwalkers_main(["settings", "--out", str(out)]) == 0
    assert f"wrote {out}: every setting with its default" in capsys.readouterr().out
    assert out.read_text(encoding="utf-8") == DEFAULT_SETTINGS_PATH.read_text(encoding="utf-8")
    assert load_settings(out).as_dict() == load_settings().as_dict()
    out.write_text("[monitor]\ndistance_cm = 60.0\n")
    assert eigenwalkers_main(["settings", "--out", str(out)]) == 1
    assert capsys.readouterr().err == (f"error: {out} already exists; a settings file is never "
                                       "overwritten. Choose another --out file.\n")
    assert out.read_text() == "[monitor]\ndistance_cm = 60.0\n"
    assert eigenwalkers_main(["settings"]) == 0
    assert capsys.readouterr().out == DEFAULT_SETTINGS_PATH.read_text(encoding="utf-8")
    missing = tmp_path / "nowhere" / "lab.toml"
    assert eigenwalkers_main(["settings", "--out", str(missing)]) == 1
    assert "nowhere" in capsys.readouterr().err and not missing.parent.exists()


@pytest.mark.parametrize(("n_trials", "stimulus_s", "blank_s", "text"), [
    (80, 7.0, 3.0, "13 min"),      # the paper's session: 80 × 10 s = 800 s
    (800, 7.0, 3.0, "2 h 13 min"),  # 8,000 s
    (6, 7.0, 3.0, "1 min"),        # 60 s
    (4, 0.5, 0.2, "3 s"),          # 2.8 s
    (5, 0.5, 0.0, "3 s"),          # 2.5 s: halves round up, as the online page's Math.round
])
def test_least_duration_of_a_session(n_trials, stimulus_s, blank_s, text):
    timing = replace_settings(load_settings(), timing={"stimulus_s": stimulus_s,
                                                       "blank_s": blank_s}).timing
    assert timing.least_duration(n_trials) == text
