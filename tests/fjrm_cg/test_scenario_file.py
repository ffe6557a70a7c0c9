"""Scenario files: round trips, the examples, and one exit-2 line per kind of bad file."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import pytest

from fjrm_cg.cli import EXIT_BAD_INPUT, EXIT_OK, main
from fjrm_cg.controllers import known_controller
from fjrm_cg.io.scenario_file import BUILTIN_SCENARIOS, builtin_scenario, read_scenario, scenario_text
from symbolic import ParameterError, ScenarioParams, UnknownControllerError

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = sorted((REPO / "examples").glob("*.toml"))


@pytest.mark.parametrize("name", list(BUILTIN_SCENARIOS))
def test_shown_scenario_reads_back_exactly(name, tmp_path):
    sc = builtin_scenario(name)
    path = tmp_path / "s.toml"
    path.write_text(scenario_text(sc))
    assert read_scenario(path) == sc


def test_show_section4_is_the_papers_scenario(tmp_path, capsys):
    assert main(["scenario", "--show", "section4"]) == EXIT_OK
    text = capsys.readouterr().out
    assert "# link-subsystem gain diag(K1) in (49) [N m/(rad/s)]" in text
    (tmp_path / "s4.toml").write_text(text)
    assert read_scenario(tmp_path / "s4.toml") == ScenarioParams.section4()


#: Examples of a task the arm cannot do: scenario --check refuses them (issue 30 item 1).
REFUSED = {"vertical_2link_full_speed.toml": "joint1: at t = 0 the reference runs 1.571 rad/s faster than the arm",
           "so101.toml": "dnismco reads the motor-side position qm, the motor velocity dqm, which [sensors] "
                         "motor_position = \"none\""}


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_examples_are_valid(path, capsys):
    """Every example reads; those of :data:`REFUSED` are refused by the task check, exit 2 with
    the joint, the time and the numbers after the per-joint lines, the others pass."""
    expected = EXIT_BAD_INPUT if path.name in REFUSED else EXIT_OK
    assert main(["scenario", "--check", str(path)]) == expected
    out, err = capsys.readouterr()
    assert "valid scenario" in out and out.count("the task needs") == read_scenario(path).n
    if path.name in REFUSED:
        error = err.rstrip("\n").splitlines()[-1]       # after the warnings, one line
        assert err.count("fjrm-cg: error:") == 1 and error.startswith("fjrm-cg: error:"), err
        assert REFUSED[path.name] in error and "the task does not fit" in error, err


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_examples_comments_are_the_declarations(path):
    """Every line but an example's own first comment lines (its description, and for an arm the
    sources of its stiffness and rotor inertia) is what `scenario --show` writes for its values:
    the comments (docs, units, bounds) cannot drift from the declarations."""
    text = path.read_text().splitlines(True)
    omit = tuple(section for section in ("gains",) if f"\n[{section}]" not in path.read_text())
    written = scenario_text(read_scenario(path), omit=omit).splitlines(True)[1:]
    own = text.index(written[0])
    assert own >= 1 and all(line.startswith("#") for line in text[:own])
    assert text[own:] == written


@pytest.mark.parametrize("section", ["gains", "dsc"])
def test_scenario_check_refuses_a_width_every_command_refuses(section, tmp_path, capsys):
    text = scenario_text(builtin_scenario("three-link"))
    head, sep, tail = text.partition(f"[{section}]")
    tail = re.sub(r"^b = 10\.0 ", "b = 0.05 ", tail, count=1, flags=re.M)
    path = tmp_path / "s.toml"
    path.write_text(head + sep + tail)
    assert main(["scenario", "--check", str(path)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{path}: {section}.b = 0.05: must be > 0.0918559" in err, err


def test_examples_cover_2_3_4_and_6_links():
    links = {read_scenario(p).n for p in EXAMPLES}
    assert {2, 3, 4, 6} <= links
    assert (REPO / "examples" / "section4.toml").is_file()
    assert read_scenario(REPO / "examples" / "section4.toml") == ScenarioParams.section4()


@pytest.mark.slow
def test_simulate_from_the_shown_file_is_byte_identical(tmp_path, cache_dir, capsys):
    assert main(["scenario", "--show", "section4"]) == EXIT_OK
    s4 = tmp_path / "s4.toml"
    s4.write_text(capsys.readouterr().out)
    a, b = tmp_path / "A", tmp_path / "B"
    common = ["--no-figures", "--cache", str(cache_dir)]
    assert main(["simulate", "--scenario", str(s4), "--out", str(a), *common]) == EXIT_OK
    assert main(["simulate", "--out", str(b), *common]) == EXIT_OK
    assert (a / "trajectory.csv").read_bytes() == (b / "trajectory.csv").read_bytes()


_GOOD = (REPO / "examples" / "section4.toml").read_text()


def _edit(pattern: str, replacement: str) -> str:
    """The Section 4 file with the first line matching ``pattern`` (in its section) replaced."""
    text, count = re.subn(pattern, replacement, _GOOD, count=1, flags=re.MULTILINE)
    assert count == 1, pattern
    return text


# (file text, what the one-line message must contain)
BAD_TEXTS = {
    "string for a per-joint number": (_edit(r"^K1 = .*$", 'K1 = "55"'),
                                      "gains.K1: expected a list of 2 numbers, one per joint, > 0 (or one number "
                                      "for all), got a string"),
    "string for a number": (_edit(r"^k1 = .*$", 'k1 = "35"'), "gains.k1: expected a number (> 0), got a string"),
    "boolean for a number": (_edit(r"^k2 = .*$", "k2 = true"), "gains.k2: expected a number (> 0), got a boolean"),
    "boolean in a list": (_edit(r"^ka = .*$", "ka = [0.1, false]"), "gains.ka[1]: expected a number, got a boolean"),
    "table for a list": (_edit(r"^Ko = .*$", "Ko = { a = 1.0 }"), "gains.Ko: expected a list of 2 numbers"),
    "list of the wrong length": (_edit(r"^Lambda = .*$", "Lambda = [50.0, 50.0, 50.0]"),
                                 "gains.Lambda: expected a list of 2 numbers, one per joint, > 0 (or one number "
                                 "for all), got a list of 3"),
    "wrong length in the plant": (_edit(r"^motor_inertias = .*$", "motor_inertias = [1.0]"),
                                  "nominal.motor_inertias: expected a list of 2 numbers"),
    "unknown key": (_edit(r"^zeta2 = .*$", "zeta2 = 0.0001\nzeta3 = 1.0"), "gains: unknown key(s) zeta3"),
    "missing key": (_edit(r"^zeta1 = .*$", ""), "gains: missing key(s) zeta1"),
    "unknown top-level key": ("horizon = 3.0\n" + _GOOD, "unknown key(s) horizon"),
    "misspelt section": (_GOOD.replace("[initial]", "[initial_state]"), "unknown key(s) initial_state"),
    "missing section": (_GOOD[:_GOOD.index("[initial]")] + _GOOD[_GOOD.index("[gains]"):], "missing key(s) initial"),
    "value out of range": (_edit(r"^zeta1 = .*$", "zeta1 = -1e-4"), "gains.zeta1 = -0.0001: must be > 0"),
    "unknown controller": (_edit(r"^controller = .*$", 'controller = "pid"'), "controller 'pid' is unknown"),
    "term with a wrong key": (_GOOD.replace("amplitude = 0.3", "amp = 0.3", 1), "reference.terms[0][0]: unknown key(s) amp"),
    "terms not a list per joint": (_edit(r"^    \[\{ amplitude = 0\.3.*joint 1$", "    { amplitude = 0.3, frequency = 2.0 },"),
                                   "reference.terms[0]: expected a list of terms"),
    "not TOML": ("K1 = [1.0,\n", "not valid TOML"),
    "empty first per-joint list": (_edit(r"^lengths = .*$", "lengths = []"),
                                   "nominal.lengths: expected a list of numbers, one per joint (at least one joint)"),
    "scalar for the key that fixes n": (_edit(r"^lengths = .*$", "lengths = 1.0"),
                                        "nominal.lengths: expected a list of numbers, one per joint (this key fixes"),
    "integer beyond a double": (_edit(r"^T = .*$", "T = 1" + "0" * 400), "T: 10000000000000000000... is too large for a double"),
    "fractional node count": (_edit(r"^nodes = 11 .*$", "nodes = 2.5"), "gains.nodes: expected an integer >= 1 and "
                                                                       "<= 1000, got 2.5 (not an integer)"),
    "node count too large": (_edit(r"^nodes = 11 .*$", "nodes = 100000000000000000000000"),
                             "gains.nodes = 100000000000000000000000: must be an integer >= 1 and <= 1000"),
    "string in a span": (_edit(r"^centre_span = .*$", 'centre_span = [-0.3, "0.3"]'),
                         "gains.centre_span[1]: expected a number, got a string"),
    "too many steps": (_edit(r"^dt = .*$", "dt = 1e-300"), "dt = 1e-300: T/dt = 1e+301 steps, at most 1e+09"),
    "T not a whole number of steps": (_edit(r"^T = .*$", "T = 0.00015"), "T = 0.00015: must be a whole number of steps"),
    "initial error beyond ka": (_edit(r"^q = .*$", "q = [0.5, 0.02]"), "with e(0) = initial.q - q_d(0)"),
    "RBF width below the recurrence's domain": (_edit(r"^b = 10\.0 .*$", "b = 0.05"),
                                                "gains.b = 0.05: must be > 0.075"),
}


@pytest.mark.parametrize("case", list(BAD_TEXTS))
def test_bad_scenario_file_is_one_line_exit_2(case, tmp_path, capsys):
    text, expected = BAD_TEXTS[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["simulate", "--scenario", str(path), "--out", str(tmp_path / "o")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert str(path) in err and expected in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("case, make, expected", [
    ("non-UTF-8", lambda p: p.write_bytes(b"name = \"\xff\xfe\"\n"), "not UTF-8 text (byte 0xff at offset 8)"),
    ("binary", lambda p: p.write_bytes(b"\x00\x01\x02ELF"), "holds NUL bytes"),
    ("directory", lambda p: p.mkdir(), "is a directory, expected a TOML file"),
    ("missing", lambda p: None, "file does not exist"),
])
def test_unreadable_scenario_path_is_one_line_exit_2(case, make, expected, tmp_path, capsys):
    path = tmp_path / "s.toml"
    make(path)
    assert main(["scenario", "--check", str(path)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err and str(path) in err, err


def test_fifo_and_byte_order_mark(tmp_path, capsys):
    import os
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    assert main(["scenario", "--check", str(fifo)]) == EXIT_BAD_INPUT        # and does not hang
    assert "not a regular file" in capsys.readouterr().err
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + _GOOD.encode())
    assert read_scenario(bom) == ScenarioParams.section4()


def test_any_name_round_trips(tmp_path):
    sc = dataclasses.replace(ScenarioParams.section4(), name='arm "A"\n\x07 \u00e9')
    path = tmp_path / "s.toml"
    path.write_text(scenario_text(sc))
    assert read_scenario(path) == sc


def test_scalar_is_broadcast_to_every_joint(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(_edit(r"^K1 = .*$", "K1 = 450"))
    assert read_scenario(path).gains.K1 == (450.0, 450.0)


def test_links_and_scenario_do_not_mix(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(_GOOD)
    assert main(["simulate", "--scenario", str(path), "--links", "3"]) == EXIT_BAD_INPUT
    assert "--links: not with --scenario" in capsys.readouterr().err


def test_command_line_overrides_are_validated(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(_edit(r"^T = .*$", "T = 0.001"))
    assert main(["simulate", "--scenario", str(path), "--dt", "0.01"]) == EXIT_BAD_INPUT
    assert "dt = 0.01: must be <= T = 0.001" in capsys.readouterr().err


def test_the_application_rejects_an_unknown_controller():
    """The record takes any controller text (symbolic.params does not import the registry);
    fjrm_cg.controllers checks it against the registry and names the key."""
    sc = dataclasses.replace(ScenarioParams.section4(), controller="pid")
    with pytest.raises(UnknownControllerError, match="ScenarioParams.controller 'pid' is unknown; allowed: dnismco"):
        known_controller(sc, owner="ScenarioParams.controller")
    assert known_controller(dataclasses.replace(sc, controller="NN-TSMD")).controller == "nn_tsmd"


def test_a_controller_alias_in_a_file_reads_as_its_registry_name(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(_edit(r"^controller = .*$", 'controller = "NN-TSMD"'))
    assert read_scenario(path).controller == "nn_tsmd"


def test_a_frequency_may_be_given_in_hz_and_the_show_comments_say_so(tmp_path):
    """issue 22: "0.5" meant as Hz was read as rad/s; frequency_hz is declared beside frequency."""
    text = scenario_text(ScenarioParams.section4())
    assert "each term {amplitude [rad], frequency [rad/s] (or frequency_hz [Hz]), phase [rad]}" in text
    hz = text.replace("{ amplitude = 0.3, frequency = 2.0, phase = 0.0 }", "{ amplitude = 0.3, frequency_hz = 0.5 }")
    path = tmp_path / "hz.toml"
    path.write_text(hz)
    term = read_scenario(path).reference.terms[0][0]
    assert term.frequency == pytest.approx(math.pi, rel=1e-15) and term.phase == 0.0
    path.write_text(text.replace("frequency = 2.0, phase = 0.0 }", "frequency = 2.0, frequency_hz = 0.3 }", 1))
    with pytest.raises(ParameterError, match=r"frequency_hz: give frequency \[rad/s\] or frequency_hz \[Hz\], not both"):
        read_scenario(path)


def test_a_scenario_without_gains_says_the_papers_apply(capsys):
    """issue 30 item 6: a scenario without [gains] used the paper's Section 4 gains silently."""
    from pathlib import Path
    path = Path(__file__).resolve().parents[2] / "examples" / "quanser_like.toml"
    assert main(["scenario", "--check", str(path)]) == EXIT_OK
    err = capsys.readouterr().err
    assert "no [gains]: the paper's Section 4 gains apply" in err and "fjrm-cg tune --scenario" in err, err
    assert main(["scenario", "--check", str(path.parent / "section4.toml")]) == EXIT_OK
    assert "no [gains]" not in capsys.readouterr().err
