"""A reference from a CSV trajectory (issue 22 item 2): scipy's cubic spline through the rows,
its derivatives the spline's, given to the controller at run time; the same runs as the
sinusoid it samples, and the C module at 0 ulp on it."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from fjrm_cg import Simulator, build_controller
from fjrm_cg.cli import EXIT_BAD_INPUT, EXIT_OK, main
from fjrm_cg.io.scenario_file import builtin_scenario, read_scenario, scenario_text
from symbolic import ParameterError, build_reference

#: The spline's interpolation error at 1 ms rows of 0.3 sin(2t) is about h^4 max|q''''| / 384 =
#: 1e-14 rad; through the closed loop the tail error moves by less than this, relative.
SPLINE_REL = 1e-6


def _write_csv(path, t, columns, header="t,q1,q2"):
    with open(path, "w") as f:
        f.write(header + "\n")
        for k, x in enumerate(t):
            f.write(",".join(repr(float(v)) for v in [x, *(c[k] for c in columns)]) + "\n")


@pytest.fixture
def csv_scenario(tmp_path):
    """Section 4 with its reference 0.3 sin(2t) given as rows every millisecond, T = 1 s."""
    t = np.arange(0, 1.0005, 1e-3)
    _write_csv(tmp_path / "traj.csv", t, [0.3 * np.sin(2 * t), 0.3 * np.sin(2 * t)])
    text = scenario_text(dataclasses.replace(builtin_scenario("section4"), T=1.0))
    text = re.sub(r"\[reference\].*?(?=\n\[disturbance\])", '[reference]\ncsv = "traj.csv"\n', text, flags=re.S)
    (tmp_path / "s.toml").write_text(text)
    return tmp_path / "s.toml"


def test_csv_is_read_relative_to_the_scenario_and_written_back_by_name(csv_scenario, tmp_path):
    sc = read_scenario(csv_scenario)
    assert sc.reference.sampled and sc.reference.csv == "traj.csv" and len(sc.reference.samples) == 1001
    text = scenario_text(sc)
    assert 'csv = "traj.csv"' in text and "\nsamples =" not in text
    (tmp_path / "again.toml").write_text(text)
    assert read_scenario(tmp_path / "again.toml") == sc
    # the spline and its derivatives against the sinusoid it samples, between rows
    qd, dqd, ddqd = (np.asarray(v).ravel() for v in build_reference(sc.reference)(0.5005))
    np.testing.assert_allclose(qd, 0.3 * np.sin(1.001), atol=1e-12)
    np.testing.assert_allclose(dqd, 0.6 * np.cos(1.001), atol=1e-8)
    np.testing.assert_allclose(ddqd, -1.2 * np.sin(1.001), atol=1e-4)


def test_csv_run_is_the_sinusoids_run(csv_scenario, cache_dir):
    sc = read_scenario(csv_scenario)
    c = build_controller("dnismco", sc)
    assert c.reference_inputs == 3 * sc.n           # a sampled reference is given at run time
    tail = Simulator(sc, c, cache_dir=cache_dir).run().metrics.tail_max_abs_e
    s4 = dataclasses.replace(builtin_scenario("section4"), T=1.0)
    ref = Simulator(s4, build_controller("dnismco", s4), cache_dir=cache_dir).run().metrics.tail_max_abs_e
    np.testing.assert_allclose(tail, ref, rtol=SPLINE_REL)


def test_compiled_form_refuses_a_csv(csv_scenario):
    with pytest.raises(ParameterError, match="reference.csv: a sampled reference is given to the controller at run time: --reference runtime"):
        build_controller("dnismco", read_scenario(csv_scenario), reference="compiled")


@pytest.mark.parametrize("body, expected", [
    ("t,q1,q2\n0,0,0\n1,0\n", "line 3: 2 values, expected 3"),
    ("x,q1,q2\n", "line 1: the header must be t"),
    ("t,q1,q2\n0,0,0\n0.5,a,0\n", "line 3, column 2: not a number"),
    ("t,q1,q2\n0,0,0\n0.5,0,0\n0.4,0,0\n1,0,0\n2,0,0\n",
     "traj.csv line 4: t = 0.40000000000000002 s: must exceed the previous line's 0.5 s by at least 1e-06 s"),
    ("t,q1,q2\n0,0,0\n5e-324,0,0\n1,0,0\n2,0,0\n", "line 3: t = 4.9406564584124654e-324 s: must exceed"),
    ("t,q1,q2\n0,0,0\n0.5,0,0\n", "has 2 rows, at least 4 needed"),
    ("t,q1,q2\n0,0,0\n0.5,nan,0\n1,0,0\n2,0,0\n", "traj.csv line 3, column 2: every value must be finite"),
    ("t,q1,q2\n0,0,0\n0.1,0,0\n0.2,0,0\n0.3,0,0\n", "its csv 'traj.csv' spans t = 0 to 0.3 s: it must cover 0 to T = 1 s"),
    ("password=hunter2\n", "line 1: the header must be t"),
], ids=["columns", "header", "number", "order", "spacing", "rows", "nan", "span", "secret"])
def test_a_bad_csv_is_one_line_exit_2(body, expected, csv_scenario, tmp_path, capsys):
    (tmp_path / "traj.csv").write_text(body)
    assert main(["scenario", "--check", str(csv_scenario)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err and "reference" in err, err
    assert err.count(str(csv_scenario)) == 1, err          # the scenario named once
    assert "hunter2" not in err and "0.5,a,0" not in err   # the file's content never echoed (issue 32 item 4)


def test_a_csv_with_a_byte_order_mark_reads_as_without(csv_scenario, tmp_path):
    """issue 36 item 4: a spreadsheet's UTF-8 BOM is dropped as the TOML reader drops it."""
    plain = read_scenario(csv_scenario)
    path = tmp_path / "traj.csv"
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    assert read_scenario(csv_scenario) == plain


#: A check that hangs on a FIFO meets this [s]: far above the check's own time on a loaded machine.
SPECIAL_FILE_TIMEOUT = 120
#: The peak memory of the checking process [bytes]: the interpreter with CasADi loaded is a few
#: hundred MB; reading /dev/zero until a MemoryError passes any such bound.
SPECIAL_FILE_RSS = 2 << 30


def _special(kind: str, path):
    """Put a FIFO, a directory or a link to /dev/zero at ``path``."""
    import os
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "directory":
        path.mkdir()
    else:
        path.symlink_to("/dev/zero")


@pytest.mark.parametrize("kind, words", [("fifo", "is a FIFO (named pipe), not a regular file"),
                                         ("directory", "is a directory"),
                                         ("dev-zero", "is a character device, not a regular file")])
@pytest.mark.parametrize("role", ["csv", "urdf"])
def test_a_special_file_as_csv_or_urdf_is_one_line_and_read_no_further(kind, words, role, csv_scenario, tmp_path,
                                                                        arm_scenario_text):
    """issue 32 item 4: a FIFO (it hung the run), /dev/zero (it read until a MemoryError) and a
    directory, given as the reference CSV or the URDF: exit 2 with one line naming the file, in
    a subprocess that ends (a hang meets the timeout) and whose peak memory stays below
    SPECIAL_FILE_RSS (reading /dev/zero would pass it); nothing here depends on the machine's
    speed, so a loaded machine passes alike."""
    import subprocess
    import sys
    if role == "csv":
        (tmp_path / "traj.csv").unlink()
        _special(kind, tmp_path / "traj.csv")
        scenario = csv_scenario
    else:
        _special(kind, tmp_path / "robot.urdf")
        scenario = tmp_path / "arm.toml"
        scenario.write_text(arm_scenario_text.format(urdf="robot.urdf"))
    code = (f"import resource, sys; from fjrm_cg.cli import main; "
            f"rc = main(['scenario', '--check', {str(scenario)!r}]); "
            f"print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stdout); sys.exit(rc)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=SPECIAL_FILE_TIMEOUT)
    assert proc.returncode == EXIT_BAD_INPUT and proc.stderr.count("\n") == 1, proc.stderr
    assert words in proc.stderr and role in proc.stderr.lower(), proc.stderr
    unit = 1 if sys.platform == "darwin" else 1024      # ru_maxrss: bytes on macOS, KiB on Linux
    assert int(proc.stdout) * unit < SPECIAL_FILE_RSS, proc.stdout


@pytest.mark.slow
def test_runtime_module_on_a_csv_matches_casadi_at_0_ulp_and_saturates(csv_scenario, tmp_path, cache_dir):
    """The C module with the runtime reference on the CSV trajectory, its torque limited: pointwise
    and in the closed loop (C API, the demo feeding the spline from its own C) at 0 ulp."""
    from fjrm_cg.studies.crosscheck import run_crosscheck
    from symbolic.params import ActuatorParams
    sc = dataclasses.replace(read_scenario(csv_scenario), T=0.2,
                             actuators=ActuatorParams(torque_limit=(3000.0, 2500.0)))
    c = build_controller("dnismco", sc)
    assert c.limited and c.reference_inputs
    records = [r for r in run_crosscheck(c, sc, work=tmp_path / "x", count=300, cache_dir=cache_dir,
                                         full_horizon=0.2) if "continuous" not in r.name]
    assert len(records) == 11 and all(r.passed and r.max_ulp == 0 for r in records), \
        [r.as_dict() for r in records if not r.passed]
    assert main(["scenario", "--check", str(csv_scenario)]) == EXIT_OK
