"""What the command line promises beyond each command's result: a light ``--help``, global
options anywhere, exit codes, typed JSON, viewers that fail fast, the caches, the parameter
file's identified stiffness."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from flexsim.cli.parser import (
    CONTROLLERS,
    EXIT_CODES,
    EXPERIMENTS,
    SHAPERS,
    SOLVERS,
    build_parser,
)
from flexsim.model.params import models_dir


def _cli(
    *args: str, env: dict[str, str] | None = None, cwd: Path | None = None
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "flexsim", *args],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        cwd=cwd,
    )


def test_parser_choices_are_the_librarys() -> None:
    from flexsim.controllers.laws import CONTROLLERS as LAWS
    from flexsim.experiments.registry import EXPERIMENTS as REGISTERED
    from flexsim.motion.shaping import SHAPERS as SHAPES
    from flexsim.planners.problem import SOLVERS as NLP_SOLVERS

    assert (CONTROLLERS, SHAPERS, EXPERIMENTS, SOLVERS) == (LAWS, SHAPES, REGISTERED, NLP_SOLVERS)


def test_help_imports_nothing_heavy() -> None:
    """--help builds the parser only: no numpy, casadi, mujoco or rerun (their imports are
    what made it slow); the time itself is in benchmarks/, not here."""
    code = (
        "import sys\nfrom flexsim.cli import main\ntry:\n    main(['--help'])\n"
        "except SystemExit:\n    pass\n"
        "print(sorted(m for m in ('numpy', 'casadi', 'mujoco', 'rerun', 'matplotlib') "
        "if m in sys.modules))"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().splitlines()[-1] == "[]"
    assert "exit codes:" in res.stdout and all(v in res.stdout for v in EXIT_CODES.values())


def test_version() -> None:
    res = _cli("--version")
    assert res.returncode == 0
    assert res.stdout.startswith("flexsim ") and "mujoco " in res.stdout and "casadi " in res.stdout


def test_global_options_after_the_command(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[geometry\n")
    for args in (
        ("--params", str(bad), "model", "params"),
        ("model", "params", "--params", str(bad)),
    ):
        res = _cli(*args)
        assert res.returncode == 2 and "not valid TOML" in res.stderr, args
    out = tmp_path / "p.npz"
    loud = _cli("plan", "ptptom", "--grid", "20", "--out", str(out))
    quiet = _cli("plan", "ptptom", "--grid", "20", "--out", str(out), "-q")
    assert loud.returncode == quiet.returncode == 0
    assert "solving with IPOPT" in loud.stderr and quiet.stderr == ""
    assert "t_e = " in quiet.stdout and f"wrote {out}" in quiet.stdout  # the result stays


def test_plan_says_which_bounds_it_planned_with(tmp_path: Path) -> None:
    from flexsim.motion.trajectory import Trajectory

    out = tmp_path / "p.npz"
    for problem in ("pctom", "ptptom"):
        res = _cli("plan", problem, "--grid", "20", "--no-elastic-limits", "--out", str(out))
        assert res.returncode == 0, res.stderr
        assert f"{problem.upper()} without the elastic bounds" in res.stdout, res.stdout
        assert Trajectory.load(out).meta["elastic_limits"] is False
    res = _cli("plan", "pctom", "--grid", "20", "--out", str(out))
    assert "PCTOM with the elastic bounds" in res.stdout, res.stdout


def test_short_version_flag_and_a_quick_experiment(tmp_path: Path) -> None:
    from flexsim.analysis.metrics import RESIDUAL_WINDOW

    res = _cli("-V")
    assert res.returncode == 0 and res.stdout.startswith("flexsim ")
    res = _cli("experiment", "fig06", "--quick", "--json", "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr
    # the quick context's short hold, as `reproduce --quick` (the full run holds 1 s)
    assert json.loads(res.stdout)["hold_s"] == pytest.approx(RESIDUAL_WINDOW + 0.05)


def test_exit_codes_and_no_output_on_failure(tmp_path: Path) -> None:
    plan = tmp_path / "plan.npz"
    res = _cli("plan", "pctom", "--grid", "20", "--limit", "Q_A=1", "--out", str(plan))
    assert res.returncode == 3 and "infeasible" in res.stderr and not plan.exists()
    res = _cli("plan", "pctom", "--grid", "20", "--start", "3,0,0", "--out", str(plan))
    assert res.returncode == 2 and "out of reach" in res.stderr and not plan.exists()
    res = _cli("plan", "pctom", "--grid", "20", "--start", "3,0", "--out", str(plan))
    assert res.returncode == 2 and "expected 3 numbers" in res.stderr
    poly = tmp_path / "poly.npz"
    assert _cli("plan", "poly", "--out", str(poly)).returncode == 0
    run = tmp_path / "run.npz"
    res = _cli(
        "simulate",
        str(poly),
        "--controller",
        "pd",
        "--integrator",
        "rk4",
        "--hold",
        "0.1",
        "--out",
        str(run),
    )
    assert res.returncode == 4 and "unstable" in res.stderr and not run.exists()
    assert "Traceback" not in res.stderr


def test_plan_json_is_a_superset_with_units_and_the_line(tmp_path: Path) -> None:
    out = tmp_path / "p.npz"
    start, end = "1.3,-0.3,-0.4", "1.2,0.8,0.4"
    args = (
        "plan",
        "ptptom",
        "--grid",
        "20",
        "--start",
        start,
        "--end",
        end,
        "--payload",
        "2",
        "--out",
        str(out),
    )
    text, js = _cli(*args), _cli(*args, "--json")
    assert text.returncode == js.returncode == 0, js.stderr
    data = json.loads(js.stdout)
    assert data["path.start"] == [1.3, -0.3, -0.4] and data["payload"] == 2.0
    assert data["units"]["t_e"] == "s" and data["units"]["payload"] == "kg"
    assert f"t_e = {data['t_e']:.4f} s" in text.stdout and str(out) in text.stdout
    assert {"t_e", "status", "iterations", "violations_pct", "out"} <= set(data)
    default = json.loads(_cli("plan", "ptptom", "--grid", "20", "--out", str(out), "--json").stdout)
    assert default["t_e"] != pytest.approx(data["t_e"], abs=1e-3)


def test_experiment_json_has_lists_not_strings(tmp_path: Path) -> None:
    res = _cli("experiment", "fig07", "--out", str(tmp_path), "--json")
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    assert data["start_m"] == pytest.approx([1.4, -0.5, -0.75]) and isinstance(
        data["q_A_start_rad"], list
    )


@pytest.mark.slow
def test_spawn_and_connect_fail_at_once(tmp_path: Path) -> None:
    poly = tmp_path / "poly.npz"
    assert _cli("plan", "poly", "--out", str(poly)).returncode == 0
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    out = tmp_path / "r.npz"
    res = _cli("simulate", str(poly), "--controller", "ac", "--out", str(out), "--spawn", env=env)
    assert res.returncode == 2 and "needs a display" in res.stderr
    assert "simulating" not in res.stderr and not out.exists()  # before any work
    assert not list(tmp_path.glob("*.rrd"))
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    res = _cli(
        "simulate",
        str(poly),
        "--controller",
        "ac",
        "--out",
        str(out),
        "--connect",
        f"rerun+http://127.0.0.1:{port}/proxy",
    )
    assert res.returncode == 2 and "no rerun viewer at" in res.stderr and not out.exists()


@pytest.mark.slow
def test_connect_streams_to_a_running_viewer(tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    # its own process group: `python -m rerun` starts the viewer binary as a child, which a
    # terminate() of the wrapper alone would leave running
    server = subprocess.Popen(
        [sys.executable, "-m", "rerun", "--serve-grpc", "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
                break
            except OSError:
                time.sleep(0.2)
        poly = tmp_path / "poly.npz"
        assert _cli("plan", "poly", "--out", str(poly)).returncode == 0
        res = _cli(
            "simulate",
            str(poly),
            "--controller",
            "ac",
            "--plant",
            "reduced",
            "--hold",
            "0.1",
            "--out",
            str(tmp_path / "r.npz"),
            "--connect",
            f"rerun+http://127.0.0.1:{port}/proxy",
            "--json",
        )
        assert res.returncode == 0, res.stderr
        assert json.loads(res.stdout)["rrd"] is None  # streamed, no file asked for
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=30)


def test_cache_info_and_clear(tmp_path: Path) -> None:
    env = {**os.environ, "FLEXSIM_CACHE": str(tmp_path)}
    code, plans = tmp_path / "codegen", tmp_path / "plans"
    code.mkdir()
    plans.mkdir()
    (plans / "a.npz").write_bytes(b"x" * 1000)
    (code / "lib.so").write_bytes(b"y" * 500)
    (code / "big-O1.c").write_text("int f;")
    (code / "background.lock").write_text(f"{os.getpid()}\n")  # a live pid: "running"
    data = json.loads(_cli("cache", "info", "--json", env=env).stdout)
    assert data["parts"]["plans"]["files"] == 1 and data["parts"]["plans"]["bytes"] == 1000
    job = data["background_compile"]
    assert job["running"] and job["pid"] == os.getpid() and job["pending"] == ["big-O1.c"]
    (plans / "gone.npz").symlink_to(tmp_path / "nowhere.npz")  # a dangling link
    res = _cli("cache", "clear", "--plans", env=env)
    assert res.returncode == 0, res.stderr
    assert not (plans / "a.npz").exists() and (code / "lib.so").exists()
    assert not (plans / "gone.npz").is_symlink()
    res = _cli("cache", "clear", env=env)
    assert res.returncode == 0 and "is running" in res.stderr
    assert not (code / "lib.so").exists()
    assert (code / "background.lock").exists() and (code / "big-O1.c").exists()  # the job's
    text = _cli("cache", "info", env=env).stdout
    assert f"background compile: pid {os.getpid()}, running" in text


def test_parameter_file_without_its_identified_stiffness(tmp_path: Path) -> None:
    base = (models_dir() / "elrob.toml").read_text()
    same = tmp_path / "copy.toml"
    same.write_text(base)
    listed = json.loads(_cli("--params", str(same), "model", "params", "--json").stdout)
    rows = {r["name"]: r["value"] for r in listed}
    assert "the same robot" in rows["reduced.stiffness source"]
    other = tmp_path / "other" / "heavier.toml"
    other.parent.mkdir()
    other.write_text(base.replace("mass = { value = 0.0,", "mass = { value = 1.5,", 1))
    res = _cli("--params", str(other), "model", "params", "--json")
    assert res.returncode == 0
    assert "no identified stiffness" in res.stderr and f"--params {other} identify" in res.stderr
    rows = {r["name"]: r["value"] for r in json.loads(res.stdout)}
    assert rows["reduced.stiffness source"] == "parameter file"
    assert rows["payload.mass"] == 1.5


def test_parser_builds_every_command() -> None:
    p = build_parser()
    for argv in (
        ["cache", "info"],
        ["plan", "pctom", "--out", "x.npz", "--start", "1,0,0"],
        ["simulate", "t.npz", "--controller", "ac", "--out", "r.npz", "-v"],
    ):
        args = p.parse_args(argv)
        assert args.handler
    assert (
        p.parse_args(["simulate", "t.npz", "--controller", "ac", "--out", "r", "-q"]).verbosity
        == -1
    )
    assert np.isclose(
        p.parse_args(["plan", "pctom", "--out", "x", "--start", "1,2,3"]).start, [1, 2, 3]
    ).all()


def test_sigterm_leaves_no_file(tmp_path: Path) -> None:
    import signal

    out = tmp_path / "p.npz"
    proc = subprocess.Popen(
        [sys.executable, "-m", "flexsim", "plan", "pctom", "--grid", "1200", "--out", str(out)],
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(3.0)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err
    assert not out.exists() and not list(tmp_path.iterdir())


def test_a_signal_after_the_command_finished_changes_nothing() -> None:
    """SIGTERM and Ctrl-C arriving once the command has returned (every output written) leave
    the program's exit code the command's, without a traceback; in a library caller's
    process ``main`` puts the previous SIGTERM handler back."""
    script = (
        "import os, signal, sys\n"
        "import flexsim.cli as cli\n"
        "before = signal.getsignal(signal.SIGTERM)\n"
        "assert cli.main(['model', 'params', '--json']) == 0\n"
        "assert signal.getsignal(signal.SIGTERM) is before\n"
        "real = cli.main\n"
        "def finished(argv=None, *, _last=False):\n"
        "    code = real(['model', 'params', '--json'], _last=_last)\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    os.kill(os.getpid(), signal.SIGINT)\n"
        "    return code\n"
        "cli.main = finished\n"
        "cli.entry()\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr and "interrupted" not in res.stderr


def test_a_recording_that_cannot_be_written_leaves_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """rerun's file writer stopping (what a full disk does) is exit 2 naming the recording,
    and neither the recording nor the run log written before it is left."""
    import rerun as rr

    from flexsim.cli import main

    poly = tmp_path / "poly.npz"
    assert main(["plan", "poly", "--duration", "0.3", "--out", str(poly), "-q"]) == 0

    def stopped(self: object, *a: object, **k: object) -> None:
        raise RuntimeError("File-writer thread shut down prematurely")

    monkeypatch.setattr(rr.RecordingStream, "flush", stopped)
    out, rrd = tmp_path / "run.npz", tmp_path / "run.rrd"
    code = main(
        [
            "simulate",
            str(poly),
            "--controller",
            "pd",
            "--plant",
            "reduced",
            "--settle",
            "0.05",
            "--hold",
            "0.05",
            "--out",
            str(out),
            "--rrd",
            str(rrd),
            "-q",
        ]
    )
    err = capsys.readouterr().err
    assert code == 2, err
    assert f"cannot write the recording {rrd}" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["poly.npz"]


def test_rerun_log_lines_are_off_unless_asked_for() -> None:
    """rerun's Rust logger (set up when rerun is imported) prints raw lines beside the
    command's own message when its file writer fails (a full disk): a command turns it off
    before anything imports rerun, unless -v asks for everything or the user set RUST_LOG."""
    code = (
        "import os, sys; from flexsim.cli import main; main(sys.argv[1:]); "
        "print(os.environ.get('RUST_LOG'))"
    )
    env = {k: v for k, v in os.environ.items() if k != "RUST_LOG"}

    def run(*args: str, **extra: str) -> str:
        res = subprocess.run(
            [sys.executable, "-c", code, *args],
            capture_output=True,
            text=True,
            timeout=120,
            env={**env, **extra},
        )
        assert res.returncode == 0, res.stderr
        return res.stdout.split()[-1]

    assert run("cache", "info", "-q") == "off"
    assert run("cache", "info", "-v") == "None"
    assert run("cache", "info", "-q", RUST_LOG="warn") == "warn"


@pytest.mark.slow
def test_a_recording_that_hits_the_file_size_limit_ends_in_one_line(tmp_path: Path) -> None:
    """A real write failure of rerun's file writer (the file-size limit, which a full disk acts
    like): exit 2 with one line naming the recording, nothing left, and no hang (rerun's flush
    of a dead writer is bounded by FLUSH_TIMEOUT, and the program ends without dropping it).
    Slow: the flush may wait that long."""
    import resource

    from flexsim.analysis.rerun_log import FLUSH_TIMEOUT

    poly, out, rrd = tmp_path / "poly.npz", tmp_path / "run.npz", tmp_path / "run.rrd"
    assert _cli("plan", "poly", "--duration", "0.3", "--out", str(poly), "-q").returncode == 0
    args = (
        "simulate",
        str(poly),
        "--controller",
        "pd",
        "--plant",
        "reduced",
        "--settle",
        "0.05",
        "--hold",
        "0.05",
        "--out",
        str(out),
        "--rrd",
        str(rrd),
        "-q",
    )
    first = _cli(*args)  # compiles what it needs, so the limited run writes only its outputs
    assert first.returncode == 0, first.stderr
    limit = (rrd.stat().st_size + out.stat().st_size) // 2  # the run log fits, the recording not
    assert out.stat().st_size < limit < rrd.stat().st_size
    out.unlink()
    rrd.unlink()

    def limited() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of a kill
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    env = {k: v for k, v in os.environ.items() if k != "RUST_LOG"}
    res = subprocess.run(
        [sys.executable, "-m", "flexsim", *args],
        capture_output=True,
        text=True,
        env=env,
        preexec_fn=limited,
        timeout=FLUSH_TIMEOUT + 120,
    )
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        f"flexsim: error: cannot write the recording {rrd}: "
    ), res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["poly.npz"]


def test_a_figure_is_written_whole_or_not_at_all(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The PDF failing (a full disk) after the PNG was written removes the PNG too."""
    import errno

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from flexsim.experiments import common
    from flexsim.infra import atomic

    real = atomic.atomic_write

    def full_for_pdf(path: Path, *a: object, **k: object) -> object:
        if Path(path).suffix == ".pdf":
            raise OSError(errno.ENOSPC, f"cannot write {path}: No space left on device")
        return real(path, *a, **k)  # type: ignore[arg-type]

    monkeypatch.setattr(common, "atomic_write", full_for_pdf)
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    with pytest.raises(OSError, match=r"fig\.pdf"):
        common.save_figure(fig, tmp_path / "fig.png", pdf=True)
    assert not list(tmp_path.iterdir())


def test_every_option_rule_is_an_error_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Each rule of the one table the commands and the library share (flexsim.infra.option_rules),
    broken by its example command line: exit 2, one line naming the option and what it is for,
    and no output written."""
    from flexsim.cli import main
    from flexsim.infra.option_rules import RULES

    traj = tmp_path / "poly.npz"
    assert main(["plan", "poly", "--duration", "0.3", "--out", str(traj), "-q"]) == 0
    capsys.readouterr()
    assert RULES and all(r.example for r in RULES)
    for rule in RULES:
        folder = tmp_path / rule.option
        folder.mkdir()
        args = [a.format(traj=traj, dir=folder) for a in rule.example]
        assert main([*args, "-q"]) == 2, rule.option
        err = capsys.readouterr().err.strip()
        flag = f"--{rule.option.replace('_', '-')}"
        assert err.startswith(f"flexsim: error: {flag} ") and f"is {rule.why}" in err, err
        assert "\n" not in err and not any(folder.iterdir()), (rule.option, err)


def test_a_study_takes_a_wall_tolerance_for_its_mode_aware_cases(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``mismatch --wall-tolerance`` is the mode-aware cases' (the study's config carries it to
    their plans); without such a case it is refused, naming them."""
    from flexsim.cli import main
    from flexsim.experiments import mismatch as mm

    seen: list[float] = []

    def study(config: Any, *a: Any, **k: Any) -> None:
        seen.append(config.wall_tolerance)
        raise KeyboardInterrupt  # stop before any plan: the options were accepted

    monkeypatch.setattr(mm, "run_study", study)
    base = [
        "mismatch",
        "--samples",
        "1",
        "--quick",
        "--wall-tolerance",
        "0.1",
        "--out",
        str(tmp_path),
        "-q",
    ]
    assert main([*base, "--cases", "pctom_mode_aware"]) == 130 and seen == [0.1]
    capsys.readouterr()
    assert main(base) == 2
    assert "the cases ['pctom_elastic'," in capsys.readouterr().err


def test_exit_codes_follow_the_error_hierarchy() -> None:
    """Each error the library raises on purpose is a FlexsimError with its exit code, and still
    the built-in exception a caller catches; anything else is a bug (exit 1)."""
    from flexsim.analysis.rerun_log import RecordingWriteError, ViewerUnavailableError
    from flexsim.cli import exit_code
    from flexsim.experiments.mismatch import StudyMismatchError
    from flexsim.experiments.study_table import StudyTableError
    from flexsim.experiments.workspace import WorkspaceMismatchError
    from flexsim.infra.errors import (
        FlexsimError,
        InfeasibleProblemError,
        InputError,
        MissingExtraError,
        PlanningError,
        SimulationUnstableError,
    )
    from flexsim.model.kinematics import UnreachableError
    from flexsim.model.params import ParameterError
    from flexsim.model.statics import EquilibriumError
    from flexsim.motion.trajectory import TrajectoryFileError
    from flexsim.sim.runlog import RunLogFileError

    inputs = (
        InputError,
        ParameterError,
        TrajectoryFileError,
        RunLogFileError,
        UnreachableError,
        StudyMismatchError,
        StudyTableError,
        WorkspaceMismatchError,
    )
    for cls in inputs:
        assert issubclass(cls, ValueError) and exit_code(cls("x")) == 2, cls
    assert exit_code(MissingExtraError("x")) == 2
    assert exit_code(PlanningError("x")) == 3 and issubclass(PlanningError, RuntimeError)
    assert exit_code(InfeasibleProblemError("x")) == 3
    assert issubclass(InfeasibleProblemError, ValueError | PlanningError)
    assert exit_code(SimulationUnstableError("x")) == 4
    assert exit_code(RecordingWriteError(28, "x")) == 2 and issubclass(RecordingWriteError, OSError)
    assert exit_code(ViewerUnavailableError("x")) == 2
    assert issubclass(EquilibriumError, FlexsimError | RuntimeError)
    assert exit_code(OSError(28, "No space left on device")) == 2
    for bug in (ValueError("operands could not be broadcast"), KeyError("q_A"), TypeError("x")):
        assert exit_code(bug) == 1, bug


def test_a_bare_exception_is_a_bug_with_its_traceback_under_v(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A ValueError from inside a library (not the project's InputError) is not reported as
    the user's bad input: exit 1, "internal error", and the traceback with -v."""
    from flexsim.cli import cmd_model, main

    def broken(*args: object, **kwargs: object) -> object:
        raise ValueError("operands could not be broadcast together with shapes (3,) (4,)")

    monkeypatch.setattr(cmd_model, "parameter_table", broken)
    assert main(["model", "params"]) == 1
    err = capsys.readouterr().err
    assert "internal error: ValueError: operands could not be broadcast" in err
    assert "Traceback" not in err
    assert main(["-v", "model", "params"]) == 1
    assert "Traceback (most recent call last)" in capsys.readouterr().err
