"""Fault injection (docs/reliability.md "Faults tried"): damaged caches, unusable output folders, a failure
at every file replacement, signals, absurd horizons, wrong types.  No run leaves a folder
whose run.json disagrees with its files."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fjrm_cg.cli import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, main
from fjrm_cg.io.rundir import RUN_MANIFEST, file_hashes
from symbolic import DnismcoGains, ParameterError, PlantParams

# --quiet: the tests count stderr lines, and a progress line (printed once a run passes 2 s, as on
# a loaded machine) is not one of the faults they look for; warnings still print.
REPO = Path(__file__).resolve().parents[2]
SHORT = ["--T", "0.05", "--no-figures", "--quiet"]


def _consistent(folder: Path) -> dict:
    """The folder's run.json names exactly its files with their SHA-256; returns the manifest."""
    manifest = json.loads((folder / RUN_MANIFEST).read_text())
    assert manifest["files"] == file_hashes(folder), folder
    return manifest


def _no_leftovers(parent: Path) -> None:
    assert not [p.name for p in parent.iterdir() if ".partial-" in p.name or ".old-" in p.name]


@pytest.mark.slow
@pytest.mark.parametrize("damage", ["truncate", "empty", "garbage"])
def test_damaged_cached_library_is_rebuilt(damage, tmp_path, capsys):
    cache, out = tmp_path / "cache", tmp_path / "A"
    assert main(["simulate", *SHORT, "--cache", str(cache), "--out", str(out)]) == EXIT_OK
    (lib,) = cache.glob("fjrm_sim_dnismco_*.so")
    data = lib.read_bytes()
    lib.write_bytes({"truncate": data[:50_000], "empty": b"", "garbage": os.urandom(len(data))}[damage])
    capsys.readouterr()
    assert main(["simulate", *SHORT, "--cache", str(cache), "--out", str(out)]) == EXIT_OK
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is damaged" in err and "rebuilding" in err, err
    assert lib.read_bytes() == data          # the same library again
    _consistent(out)


@pytest.mark.slow
def test_unusable_cache_falls_back_to_a_private_one(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert main(["simulate", *SHORT, "--cache", str(blocker / "cache"), "--out", str(tmp_path / "A")]) == EXIT_OK
    err = capsys.readouterr().err
    assert "is unusable" in err and "private temporary cache" in err and err.count("\n") == 1


@pytest.mark.slow
def test_stale_tmp_files_are_removed(tmp_path):
    cache = tmp_path / "cache"
    cache.mkdir()
    stale, fresh = cache / ".x.so.1.tmp", cache / ".y.so.2.tmp"
    for f in (stale, fresh):
        f.write_bytes(b"")
    old = time.time() - 2 * 86_400
    os.utime(stale, (old, old))
    assert main(["simulate", *SHORT, "--cache", str(cache), "--out", str(tmp_path / "A")]) == EXIT_OK
    assert not stale.exists() and fresh.exists()


@pytest.mark.parametrize("command", [["simulate", *SHORT], ["sweep", "--n", "1", "--seed", "0", "--T", "0.05"],
                                     ["deploy-study", "--T", "0.05", "--Ts", "1e-4"], ["verify"],
                                     ["crosscheck", "--T", "0.01", "--count", "10"]])
@pytest.mark.parametrize("kind", ["a file", "below a file"])
def test_unusable_out_exits_2_at_once(command, kind, tmp_path, capsys):
    """Refused before anything is computed (the handler never runs: its compile cache is not
    even created), which no machine's speed changes."""
    blocker = tmp_path / "file"
    blocker.write_text("x")
    out = blocker if kind == "a file" else blocker / "out"
    cache = tmp_path / "cache"
    assert main([*command, "--cache", str(cache), "--out", str(out)]) == EXIT_BAD_INPUT
    assert not cache.exists()
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out" in err and "Traceback" not in err, err
    assert blocker.read_text() == "x"


@pytest.mark.slow
def test_failed_run_folder_holds_only_the_failure(tmp_path, capsys, cache_dir):
    out = tmp_path / "A"
    assert main(["simulate", "--T", "0.05", "--cache", str(cache_dir), "--out", str(out)]) == EXIT_OK
    assert (out / "trajectory.csv").is_file() and (out / "fig05.png").is_file()
    # dt = 2e-3 s is outside RK4's stability region for zeta = 1e-4 s: the run diverges
    assert main(["simulate", "--T", "0.1", "--dt", "2e-3", "--cache", str(cache_dir), "--out", str(out)]) == 3
    # the failure record, and what the run left to diagnose it (issue 30 item 6): its rows up to
    # the stop, the torque's terms there and their figures; nothing of the previous run
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", RUN_MANIFEST, "stopped_run.png",
                                                     "torque_split.png", "trajectory.csv"]
    record = json.loads((out / "metrics.json").read_text())
    assert record["status"] == "failed" and record["command"] == "simulate"
    rows = (out / "trajectory.csv").read_text().splitlines()
    assert len(rows) >= 2 and float(rows[-1].split(",")[0]) <= record["time"]
    assert set(record["torque_split"]["terms"]) == {"feedback", "integral", "barrier", "feedforward", "nn", "do",
                                                    "filters"}
    assert record["T"] == 0.1 and record["dt"] == 2e-3 and record["controller"] == "dnismco"
    assert _consistent(out)["status"] == "run failed"


@pytest.mark.slow
def test_a_failure_at_every_file_replacement_leaves_a_whole_run(tmp_path, cache_dir, monkeypatch, capsys):
    """Make the k-th os.replace of a run fail, for every k: --out then holds the previous
    whole run, or (when the failure comes after the swap) the new one, never a mix."""
    out = tmp_path / "A"
    args = ["simulate", "--T", "0.05", "--cache", str(cache_dir), "--out", str(out)]
    assert main(args) == EXIT_OK
    previous = _consistent(out)
    real = os.replace
    k = 0
    while True:
        k += 1
        calls = 0

        def failing(src, dst, *, _k=k):
            nonlocal calls
            calls += 1
            if calls == _k:
                raise OSError(28, "No space left on device", str(dst))
            return real(src, dst)

        monkeypatch.setattr(os, "replace", failing)
        status = main(args)
        monkeypatch.setattr(os, "replace", real)
        now = _consistent(out)
        _no_leftovers(tmp_path)
        if status == EXIT_OK:       # k beyond the run's replacements: the run went through
            assert k > 1
            break
        assert status == EXIT_FAILED
        assert now == previous      # the previous whole run, untouched
        assert "No space left on device" in capsys.readouterr().err
    assert k >= 4                   # csv, metrics, several figures, run.json were each tried


@pytest.mark.parametrize("command", [["simulate"], ["reproduce", "--no-crosscheck"], ["sweep", "--n", "1", "--seed", "0"],
                                     ["deploy-study"], ["crosscheck"]])
def test_absurd_horizon_is_exit_2(command, tmp_path, capsys):
    assert main([*command, "--T", "1e308", "--out", str(tmp_path / "o"), "--quiet"]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "steps" in err and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()
    _no_leftovers(tmp_path)


@pytest.mark.parametrize("make, message", [
    (lambda: DnismcoGains(**{**DnismcoGains.section4().__dict__, "K1": "55"}), "K1: expected a sequence"),
    (lambda: DnismcoGains(**{**DnismcoGains.section4().__dict__, "k1": "35"}), "k1: expected a number, got '35'"),
    (lambda: DnismcoGains(**{**DnismcoGains.section4().__dict__, "k1": True}), "k1: expected a number, got True"),
    (lambda: DnismcoGains(**{**DnismcoGains.section4().__dict__, "K1": {500.0, 400.0}}), "K1: expected a sequence"),
    (lambda: DnismcoGains(**{**DnismcoGains.section4().__dict__, "Ko": {"a": 1.0, "b": 2.0}}), "Ko: expected a seq"),
    (lambda: DnismcoGains(**{**DnismcoGains.section4().__dict__, "K1": (500.0, 500.0, 500.0)}),
     "K2: has 2 entries, expected 3 (one per joint, as K1)"),
    (lambda: PlantParams(**{**PlantParams.section4_nominal().__dict__, "gravity": -9.8}), "gravity = -9.8: must be >= 0"),
])
def test_python_api_rejects_wrong_types(make, message):
    with pytest.raises(ParameterError, match=message.replace("(", r"\(").replace(")", r"\)")):
        make()


def _ours(marker: str) -> list[int]:
    """PIDs of live processes whose command line holds ``marker`` (workers are forks)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if marker in (entry / "cmdline").read_bytes().decode(errors="replace"):
                    pids.append(int(entry.name))
            except OSError:
                pass
    return pids


def _start(argv: list[str], out: Path) -> subprocess.Popen:
    """``fjrm-cg argv --out out`` in the background, returned once its staging folder exists."""
    proc = subprocess.Popen([sys.executable, "-m", "fjrm_cg.cli", *argv, "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not list(out.parent.glob(f".{out.name}.partial-*")):
        time.sleep(0.02)
    return proc


def _start_reproduce(tmp_path: Path, cache_dir: Path) -> tuple[subprocess.Popen, Path]:
    out = tmp_path / "R"
    proc = _start(["reproduce", "--T", "5", "--no-crosscheck", "--quiet", "--cache", str(cache_dir)], out)
    time.sleep(1.0)             # the pool is up and the runs are going
    assert proc.poll() is None, proc.communicate()
    return proc, out


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_reproduce_interrupted_leaves_no_orphan_and_no_partial_folder(sig, tmp_path, cache_dir):
    proc, out = _start_reproduce(tmp_path, cache_dir)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    if sig == signal.SIGINT:
        assert proc.returncode == EXIT_INTERRUPTED
        assert err.count("\n") == 1 and "interrupted" in err and "Traceback" not in err, err
        _no_leftovers(tmp_path)
    deadline = time.time() + 10
    while _ours(str(out)) and time.time() < deadline:
        time.sleep(0.1)
    assert _ours(str(out)) == []      # every pool worker ended with its parent
    assert not out.exists()


def test_pool_never_has_more_workers_than_tasks():
    from fjrm_cg.run.pool import worker_count
    assert worker_count(11, 1500) == 11 and worker_count(3) <= 3 and worker_count(0) == 1


@pytest.mark.slow
def test_files_added_to_a_previous_run_are_never_deleted(tmp_path, capsys):
    """A run replaces a previous run's folder whole: not when the user has put files of their
    own in it (found by the new trial: they were deleted without a word)."""
    out = tmp_path / "run"
    assert main(["simulate", *SHORT, "--out", str(out)]) == EXIT_OK
    (out / "my_analysis.txt").write_text("keep")
    capsys.readouterr()
    assert main(["simulate", *SHORT, "--out", str(out)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "did not write (my_analysis.txt)" in err, err
    assert (out / "my_analysis.txt").read_text() == "keep"
    (out / "my_analysis.txt").unlink()
    assert main(["simulate", *SHORT, "--out", str(out)]) == EXIT_OK
    import shutil
    metrics = (out / "metrics.json").read_bytes()
    cases = ((lambda: (out / "sub").mkdir(), lambda: (out / "sub").rmdir(), "(sub/)"),    # an empty folder
             (lambda: ((out / "sub").mkdir(), (out / "sub" / "run.json").write_text("x")),
              lambda: shutil.rmtree(out / "sub"), "sub/run.json"),
             (lambda: (out / "metrics.json").write_text("{}"), lambda: (out / "metrics.json").write_bytes(metrics),
              "edited since the run (metrics.json)"))
    for make, undo, named in cases:
        make()
        capsys.readouterr()
        assert main(["simulate", *SHORT, "--out", str(out)]) == EXIT_BAD_INPUT
        assert named in capsys.readouterr().err
        undo()
    (out / "run.json").write_text("{")          # a damaged manifest: refuse, do not guess
    assert main(["simulate", *SHORT, "--out", str(out)]) == EXIT_BAD_INPUT
    assert "is damaged" in capsys.readouterr().err


def test_a_folder_that_is_not_a_run_is_never_replaced(tmp_path, capsys, monkeypatch):
    precious = tmp_path / "mine"
    (precious / "sub").mkdir(parents=True)
    (precious / "notes.txt").write_text("keep")
    assert main(["simulate", *SHORT, "--out", str(precious)]) == EXIT_BAD_INPUT
    assert "not an fjrm-cg run" in capsys.readouterr().err
    assert (precious / "notes.txt").read_text() == "keep" and (precious / "sub").is_dir()
    monkeypatch.chdir(precious / "sub")
    for out in (".", ".."):
        assert main(["simulate", *SHORT, "--out", out]) == EXIT_BAD_INPUT
        assert "the working folder or above it" in capsys.readouterr().err
    assert (precious / "notes.txt").read_text() == "keep"


def test_malformed_scheduler_address_is_exit_2(tmp_path, capsys):
    pytest.importorskip("distributed")
    assert main(["sweep", "--n", "1", "--seed", "0", "--T", "0.05", "--scheduler", "foo",
                 "--out", str(tmp_path / "s"), "--quiet"]) == EXIT_BAD_INPUT
    assert "not a scheduler address" in capsys.readouterr().err


@pytest.mark.slow
def test_a_second_writer_into_the_same_out_is_refused_at_once(tmp_path, cache_dir):
    """Two commands into one --out: the second exits 2 with one line (the lock beside the
    folder), the first finishes and its files stay (issue 20; before, both said they wrote)."""
    proc, out = _start_reproduce(tmp_path, cache_dir)
    try:
        second = subprocess.run([sys.executable, "-m", "fjrm_cg.cli", "simulate", *SHORT, "--out", str(out)],
                                capture_output=True, text=True, timeout=120)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=60)
    assert second.returncode == EXIT_BAD_INPUT
    assert second.stderr.count("\n") == 1 and "another fjrm-cg command" in second.stderr, second.stderr
    assert f"pid {proc.pid}" in second.stderr
    _no_leftovers(tmp_path)


#: Our packages: a traceback through any of them is ours.
_OURS = ("fjrm_cg", "symbolic", "codegen", "verification")
#: What the console script runs (pip's entry-point wrapper imports the package, then calls main).
_ENTRY = "import sys; from fjrm_cg.cli import main; sys.exit(main())"
#: The modules the entry point's own import runs at module level before main() (the package, the
#: command line's package and its status codes): a traceback whose only frames of ours are theirs,
#: at module level, is the import, before any command has run.
_ENTRY_MODULES = ("fjrm_cg/__init__.py", "fjrm_cg/cli/__init__.py", "fjrm_cg/cli/status.py")
_FRAME = re.compile(r'File "(?P<path>[^"]+)", line \d+, in (?P<name>\S+)')


def _only_the_entry_import(err: str) -> bool:
    """``err`` is a traceback of the entry point's import of fjrm_cg.cli: no frame of ours but
    those modules' top levels (a KeyboardInterrupt while ``import signal`` runs in one of them,
    say; seen at 0.05 s on a loaded machine)."""
    frames = [(m["path"], m["name"]) for m in _FRAME.finditer(err)]
    ours = [(path, name) for path, name in frames if any(f"/{pkg}/" in path for pkg in _OURS)]
    return ("Traceback" in err and ", in main" not in err and bool(frames)
            and all(name == "<module>" and path.endswith(_ENTRY_MODULES) for path, name in ours))


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.0, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0])
def test_ctrl_c_at_any_moment_is_one_line_and_exit_130(delay, tmp_path):
    """SIGINT while the interpreter, the libraries or the run load, or while it runs: one
    line and exit 130, never a traceback (issue 20).  A signal before the interpreter has
    installed its own handler ends the process by SIGINT, silently, which a shell also reports
    as 130 (or, while CPython sets up its own streams, its own "Fatal Python error", exit 1);
    one in the milliseconds while the entry point imports ``fjrm_cg.cli`` itself
    (sys and the exit codes, before ``main`` runs) is Python's own traceback: nothing of a
    command has run then (docs/reliability.md)."""
    proc = subprocess.Popen([sys.executable, "-c", _ENTRY, "simulate", "--T", "2", "--no-figures",
                             "--cache", str(tmp_path / "cache"), "--out", str(tmp_path / "S")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == EXIT_OK:      # the run ended before the signal (a fast machine)
        return
    entry_import = _only_the_entry_import(err)
    if proc.returncode == -signal.SIGINT:
        # killed by the signal: silently before the interpreter's handler, or after Python's own
        # KeyboardInterrupt traceback of the entry point's import of fjrm_cg.cli (3.11 re-raises
        # SIGINT on an unhandled KeyboardInterrupt, so that window ends here too; seen at 0.05 s
        # on a loaded machine), with no frame of ours past those imports' top levels
        assert err == "" or entry_import, err
    elif "Traceback" in err and "<frozen site>" in err and not any(f"/{pkg}/" in err for pkg in _OURS):
        pass        # the interpreter's own startup (site-packages' .pth files), before any code of ours
    elif err.startswith("Fatal Python error: init_") and not any(f"/{pkg}/" in err for pkg in _OURS):
        pass        # earlier still: CPython setting up its own streams (init_sys_streams, <frozen codecs>;
                    # seen once on a loaded machine at 0.02 s), exit 1, before site or any code of ours
    elif entry_import:
        pass        # the entry point's own import of fjrm_cg.cli (sys and the status codes), before main
    else:
        assert proc.returncode == EXIT_INTERRUPTED, (proc.returncode, err)
        assert err.count("\n") == 1 and "interrupted" in err, err
    assert not (tmp_path / "S").exists()


@pytest.mark.slow
def test_a_file_added_during_the_run_is_never_deleted(tmp_path, cache_dir):
    """The commit checks the old folder again under the lock (issue 24 item 2: a user's
    my_notes.txt created during `simulate --T 60` was deleted, exit 0): exit 2, one line naming
    the file and the kept new run, both runs there."""
    out = tmp_path / "sim"
    assert main(["simulate", *SHORT, "--cache", str(cache_dir), "--out", str(out)]) == EXIT_OK
    before = _consistent(out)
    proc = _start(["simulate", "--T", "60", "--no-figures", "--quiet", "--cache", str(cache_dir)], out)
    assert proc.poll() is None, proc.communicate()
    (out / "my_notes.txt").write_text("keep")
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == EXIT_BAD_INPUT, err
    assert err.count("\n") == 1 and "my_notes.txt" in err and "nothing was deleted" in err, err
    kept = [p for p in tmp_path.iterdir() if p.name.startswith("sim.new-")]
    assert len(kept) == 1 and str(kept[0]) in err, err
    assert (out / "my_notes.txt").read_text() == "keep"
    assert json.loads((out / RUN_MANIFEST).read_text()) == before      # the old run, whole
    assert _consistent(kept[0])["arguments"][:3] == ["simulate", "--T", "60"]
    _no_leftovers(tmp_path)


def test_leftover_names_are_matched_literally(tmp_path, capsys):
    """`--out 'DIR/*'` deleted DIR/.other.partial-999999/ (the leftover pattern was a glob)."""
    other = tmp_path / ".other.partial-999999"
    other.mkdir()
    (other / "f.txt").write_text("keep")
    ours = tmp_path / ".*.partial-999999"          # a killed run into 'DIR/*' itself: removed
    ours.mkdir()
    assert main(["simulate", *SHORT, "--out", str(tmp_path / "*")]) == EXIT_OK
    assert (other / "f.txt").read_text() == "keep"
    assert not ours.exists()
    _consistent(tmp_path / "*")


def test_a_symlink_loop_as_out_is_one_line(tmp_path, capsys):
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    assert main(["simulate", *SHORT, "--out", str(tmp_path / "a")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "symlink loop" in err and "Traceback" not in err, err


def test_a_replaced_folder_keeps_its_mode_and_owner(tmp_path, capsys):
    """An empty --out of another user with mode 1777 came back as root's with mode 755."""
    out = tmp_path / "shared"
    out.mkdir()
    os.chmod(out, 0o1777)
    root = os.geteuid() == 0
    if root:
        os.chown(out, 12345, 12345)
    for _ in range(2):                  # an empty folder, then a previous run
        assert main(["simulate", *SHORT, "--out", str(out)]) == EXIT_OK
        st = out.stat()
        assert st.st_mode & 0o7777 == 0o1777
        if root:
            assert (st.st_uid, st.st_gid) == (12345, 12345)
    _consistent(out)


def test_a_long_compile_is_announced_first(monkeypatch):
    """n = 12 simulated in 3 min, 166 s of it compiling, without a word (issue 24 item 9): the
    recorded law predicts it and the simulator hands the cache its notice (the compile is not
    run here)."""
    import fjrm_cg.run.loop as loop
    from fjrm_cg.run.compile_time import LONG_COMPILE_S, expected_compile_s, long_compile_notice
    from fjrm_cg.controllers import build_controller
    from fjrm_cg.run.simulate import Simulator
    from symbolic import ScenarioParams
    assert expected_compile_s(8) < LONG_COMPILE_S < expected_compile_s(12)
    assert 60 < expected_compile_s(12) < 90 and expected_compile_s(2) < 1.5
    assert long_compile_notice(2) is None
    assert long_compile_notice(12).startswith("building the simulator for n = 12 links is expected to")
    notices = []

    def no_compile(*args, notice=None, **kwargs):
        notices.append(notice)
        raise RuntimeError("not compiled in this test")
    monkeypatch.setattr(loop, "compile_and_load", no_compile)
    monkeypatch.setattr(loop, "long_compile_notice", lambda n: f"notice for n = {n}")
    scenario = ScenarioParams.section4(links=3, T=0.01)
    with pytest.raises(RuntimeError, match="not compiled"):
        Simulator(scenario, build_controller("dnismco", scenario))
    assert notices == ["notice for n = 3"]


def test_the_cache_logs_the_notice_before_a_build_and_never_on_a_hit(tmp_path):
    """The long-compile notice comes from the cache, which alone knows a miss from a hit: on
    the fjrm_cg logger the CLI prints (it stops propagation there, so the test listens on it)."""
    import logging

    import casadi as ca
    from codegen.pipeline import compile_and_load
    seen: list[str] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            seen.append(record.getMessage())
    x = ca.SX.sym("x")
    f = ca.Function("fjrm_notice_f", [x], [2 * x])
    handler = Keep(level=logging.WARNING)
    logger = logging.getLogger("fjrm_cg")
    logger.addHandler(handler)
    try:
        compile_and_load([f], tmp_path / "cache", "fjrm_notice", notice="a long wait")
        assert seen == ["a long wait"]
        _, loaded = compile_and_load([f], tmp_path / "cache", "fjrm_notice", notice="a long wait")
    finally:
        logger.removeHandler(handler)
    assert seen == ["a long wait"] and float(loaded["fjrm_notice_f"](3)) == 6.0


def _compilers_below(marker: str) -> list[int]:
    """PIDs of live compiler processes (gcc's driver, cc1, as, ld) whose command line names
    ``marker`` (a test's own cache folder)."""
    out = []
    for pid in _ours(marker):
        try:
            exe = (Path("/proc") / str(pid) / "cmdline").read_bytes().split(b"\0")[0].decode(errors="replace")
        except OSError:
            continue
        if Path(exe).name.startswith(("gcc", "cc1", "as", "ld", "collect2", "cc")):
            out.append(pid)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_killed_compile_leaves_no_compiler_and_no_tmp_library(sig, tmp_path):
    """issue 36 item 2: SIGTERM or SIGKILL to a command while gcc builds its simulator (the Panda's,
    a few seconds): no compiler process left 2 s later (it ran on as an orphan, up to 50 minutes
    for a 50-joint module), SIGTERM is exit 143 with one line, and the next run removes a
    temporary library a killed build left (its writer's pid gone) and loads only what it builds."""
    cache = tmp_path / "killcache"
    cache.mkdir(mode=0o700)
    argv = [sys.executable, "-m", "fjrm_cg.cli", "simulate", "--scenario", str(REPO / "examples" / "panda.toml"),
            "--T", "0.001", "--no-figures", "--quiet", "--cache", str(cache), "--out", str(tmp_path / "out")]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not _compilers_below(str(cache)) and proc.poll() is None:
        time.sleep(0.01)
    assert _compilers_below(str(cache)), "the compiler was never seen running: " + proc.communicate()[1]
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    if sig == signal.SIGTERM:
        assert proc.returncode == 143 and err.count("\n") == 1 and "terminated" in err, (proc.returncode, err)
    else:
        assert proc.returncode == -signal.SIGKILL
    time.sleep(2.0)
    assert _compilers_below(str(cache)) == []
    dead = subprocess.Popen(["true"])
    dead.wait()
    left = cache / f".fjrm_sim_dnismco_0123456789abcdef.so.pid{dead.pid}.tmp"
    left.write_bytes(b"\x7fELF half a library")
    assert main([*argv[3:-2], "--out", str(tmp_path / "again")]) == EXIT_OK
    assert list(cache.glob(".*.tmp")) == [] and list((cache / "index").glob(".*.tmp")) == []


def test_a_guarded_command_dies_with_its_caller(tmp_path):
    """codegen.pipeline.run_guarded: the command (here a shell and its child sleeps, one process
    group) ends within 2 s of its caller's SIGKILL, which no handler can catch."""
    marker = f"{time.time_ns() % 10**9}.25"
    code = ("import sys; sys.path.insert(0, %r); from codegen.pipeline import run_guarded; "
            "run_guarded(['sh', '-c', 'sleep %s & sleep %s; wait'])" % (str(REPO), marker, marker))
    caller = subprocess.Popen([sys.executable, "-c", code])
    deadline = time.time() + 60
    while time.time() < deadline and len(_ours(f"sleep {marker}")) < 3:
        time.sleep(0.01)
    assert len(_ours(f"sleep {marker}")) >= 2          # the shell and its sleeps
    caller.kill()
    caller.wait()
    time.sleep(2.0)
    assert _ours(f"sleep {marker}") == []


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, EXIT_INTERRUPTED), (signal.SIGTERM, 143)])
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_signal_python_swallows_still_stops_the_command(sig, code, tmp_path, monkeypatch, capsys):
    """issue 36 item 3: a signal whose exception is raised inside a ``__del__`` (a finalizer: CPython
    prints "Exception ignored" and goes on) gave exit 0 and a whole run; the command now checks
    for it before committing: the signal's exit status, and no run folder."""
    import importlib

    module = importlib.import_module("fjrm_cg.cli.simulate")
    real = module.run

    class Swallowed:
        def __del__(self):
            os.kill(os.getpid(), sig)

    def run(args, ctx):
        Swallowed()         # collected at once: the handler runs inside __del__
        return real(args, ctx)

    monkeypatch.setattr(module, "run", run)
    out = tmp_path / "out"
    assert main(["simulate", *SHORT, "--out", str(out)]) == code
    assert not out.exists()
    captured = capsys.readouterr()
    assert "wrote" in captured.out                      # swallowed: the run went on to its end ...
    assert captured.err.count("\n") == 1                # ... and was stopped before its commit


def test_a_signal_during_the_commit_waits_for_it(tmp_path, monkeypatch, capsys):
    """Review of issue 36: a SIGINT between the commit's renames left --out missing while the
    message said the previous run was untouched; the commit now holds SIGINT and SIGTERM, so a
    signal sent during it ends the command after it, the new run whole in --out."""
    from fjrm_cg.io import rundir
    out = tmp_path / "out"
    assert main(["simulate", *SHORT, "--out", str(out)]) == EXIT_OK
    real = rundir.RunFolder.commit

    def commit(self, **kw):
        os.kill(os.getpid(), signal.SIGINT)       # held: delivered when the commit returns
        return real(self, **kw)

    monkeypatch.setattr(rundir.RunFolder, "commit", commit)
    assert main(["simulate", *SHORT, "--T", "0.07", "--out", str(out)]) == EXIT_INTERRUPTED
    assert "interrupted just after the run was written whole" in capsys.readouterr().err
    assert json.loads((out / "metrics.json").read_text())["T"] == pytest.approx(0.07)


@pytest.mark.parametrize("pending", [True, False])
def test_a_signal_that_surfaces_as_an_import_error_is_the_interrupt(pending, monkeypatch, capsys):
    """A SIGINT inside a C extension's import comes out as its ImportError (numpy's
    "PyCapsule_Import could not import module datetime", seen at 0.05 s under load): with the
    signal remembered it is one line and exit 130; an ImportError without a signal is raised."""
    import fjrm_cg.cli as cli

    def importing(name):
        if pending:
            try:
                os.kill(os.getpid(), signal.SIGINT)      # the handler records it and raises
                time.sleep(1.0)
            except KeyboardInterrupt:
                pass                                     # swallowed by the extension's import
        raise ImportError("PyCapsule_Import could not import module \"datetime\"")

    monkeypatch.setattr(cli.importlib, "import_module", importing)
    if not pending:
        with pytest.raises(ImportError):
            main(["simulate"])
        return
    assert main(["simulate"]) == EXIT_INTERRUPTED
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["fjrm-cg: interrupted; no output written (the previous run, if any, is untouched)"]
