"""A mismatch study cannot mix results, refuses specs that cannot work, survives a dead worker,
and runs on a TLS Dask cluster."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import socket
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest

from flexsim.experiments import mismatch
from flexsim.experiments.mismatch import StudyConfig, StudyMismatchError, run_study
from flexsim.experiments.study_exec import check_connect_timeout, check_scheduler, execute
from flexsim.experiments.study_table import StudyTableError, read_rows
from flexsim.model.params import ParameterError, load_params
from flexsim.model.sampling import Perturbation

CONFIG = StudyConfig(samples=2, seed=3, cases=("ptptom_elastic",), grid=30, hold=0.55)


def _spec(**kw: object) -> tuple[Perturbation, ...]:
    base = {
        "name": "payload",
        "key": "payload.mass",
        "mode": "value",
        "distribution": "uniform",
        "low": 0.0,
        "high": 2.0,
    }
    return (Perturbation(**{**base, **kw}),)  # type: ignore[arg-type]


def test_reserved_and_repeated_names_and_cases_are_refused() -> None:
    for name in ("t_e", "case", "sample", "error", "residual_vibration"):
        with pytest.raises(ParameterError, match="columns of the study table"):
            StudyConfig(spec=_spec(name=name))
    with pytest.raises(ValueError, match="more than once"):
        StudyConfig(cases=("pctom_elastic", "pctom_elastic"))
    with pytest.raises(ValueError, match="no cases"):
        StudyConfig(cases=())
    with pytest.raises(ValueError, match="samples must be 1"):
        StudyConfig(samples=10**8)
    with pytest.raises(ValueError, match="seed must be"):
        StudyConfig(seed=-1)


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        (_spec(low=-1.0), r"payload.*at -1: .*must be >= 0"),
        (
            _spec(name="delay", key="sim.sensor_delay", mode="value", low=0.0, high=0.5),
            r"sensor_delay must be in \[0, 0.1\]",
        ),
        (
            _spec(name="far", key="path.end", mode="scale", low=0.9, high=1.1),
            "does not change the simulated MJCF robot",
        ),
        (
            _spec(name="bound", key="limits.Q_A", mode="scale", low=0.9, high=1.1),
            "does not change the simulated MJCF robot",
        ),
    ],
)
def test_spec_ranges_are_checked_before_running(
    spec: tuple[Perturbation, ...], match: str, tmp_path: Path
) -> None:
    with pytest.raises(ParameterError, match=match):
        run_study(dataclasses.replace(CONFIG, spec=spec), tmp_path, workers=1)
    assert not (tmp_path / "table.csv").exists()


def test_a_folder_of_another_study_or_code_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cfg = dataclasses.replace(CONFIG, spec=_spec())
    run_study(cfg, tmp_path, workers=1)
    with pytest.raises(StudyMismatchError, match="different study"):
        run_study(dataclasses.replace(cfg, seed=4), tmp_path, workers=1)
    # the same config after a code change is another study too
    monkeypatch.setattr(mismatch, "source_digest", lambda *m, **k: "changed code")
    with pytest.raises(StudyMismatchError, match="different study"):
        run_study(cfg, tmp_path, workers=1)
    monkeypatch.undo()
    # rows without their config: the study they belong to is unknown
    (tmp_path / "study.json").unlink()
    with pytest.raises(StudyMismatchError, match="is missing"):
        run_study(dataclasses.replace(cfg, seed=9), tmp_path, workers=1)
    for text, match in (("", "is empty"), ("{", "not valid JSON"), ("[1]", "not a flexsim")):
        (tmp_path / "study.json").write_text(text)
        with pytest.raises(StudyMismatchError, match=match):
            run_study(cfg, tmp_path, workers=1)


def test_a_bad_table_row_is_named(tmp_path: Path) -> None:
    cols = ["sample", "case", "error"]
    table = tmp_path / "table.csv"
    table.write_text("sample,case,error\n0,ptptom_elastic,\nx,ptptom_elastic,\n")
    with pytest.raises(StudyTableError, match=r"line 3: sample 'x'"):
        read_rows(table, cols, ("ptptom_elastic",), 2)
    table.write_text("sample,case,error\n0,nonsense,\n")
    with pytest.raises(StudyTableError, match="case 'nonsense'"):
        read_rows(table, cols, ("ptptom_elastic",), 2)
    table.write_text("a,b\n1,2\n")
    with pytest.raises(StudyTableError, match="header"):
        read_rows(table, cols)


def test_workers_are_validated(tmp_path: Path) -> None:
    for bad in (0, -4):
        with pytest.raises(ValueError, match="workers must be 1"):
            run_study(CONFIG, tmp_path, workers=bad)


_run_sample = mismatch.run_sample


def _die_on_sample(task: mismatch.SampleTask, trajectories: object) -> list[dict[str, object]]:
    """In a pool worker: sample 1 kills its worker; the others run."""
    if task.index == 1:
        os.kill(os.getpid(), signal.SIGKILL)
    return _run_sample(task, trajectories)  # type: ignore[arg-type]


@pytest.mark.slow
def test_a_dead_worker_fails_its_sample_and_the_study_goes_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(mismatch, "run_sample", _die_on_sample)
    cfg = dataclasses.replace(CONFIG, samples=3)
    table = run_study(cfg, tmp_path, workers=2)
    rows = {int(r["sample"]): r for r in read_rows(table)}
    assert sorted(rows) == [0, 1, 2]
    assert rows[1]["error"].startswith("worker died")
    assert rows[0]["error"] == "" and rows[2]["error"] == ""


def test_scheduler_addresses_are_checked_and_every_plain_tcp_is_warned() -> None:
    said: list[str] = []
    # where a scheduler listens cannot be told from the address: loopback is warned too
    for address in ("tcp://10.1.2.3:8786", "tcp://127.0.0.1:8786"):
        said.clear()
        check_scheduler(address, None, said.append)
        assert said and "anyone who can reach its port" in said[0] and "does not tell" in said[0]
    with pytest.raises(ValueError, match="needs --tls-ca-file"):
        check_scheduler("tls://127.0.0.1:8786", None, said.append)
    with pytest.raises(ValueError, match="must be tcp://host:port or tls://"):
        check_scheduler("http://x:1", None, said.append)
    for bad in (
        "tcp://127.0.0.1:80x",
        "tcp://127.0.0.1",
        "tcp://:8786",
        "tcp://h:0",
        "tcp://h:70000",
    ):
        with pytest.raises(ValueError, match="a host and a port in 1-65535"):
            check_scheduler(bad, None, said.append)
    for bad_s in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="--connect-timeout must be a time > 0 s"):
            check_connect_timeout(bad_s)


def test_a_scheduler_that_does_not_answer_fails_within_its_timeout() -> None:
    import time

    pytest.importorskip("distributed")  # imported here, so the bound below is the connect's
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: nothing listens there
    t0 = time.monotonic()
    with pytest.raises(
        OSError,
        match=rf"no Dask scheduler answered at tcp://127.0.0.1:{port} "
        r"within 1 s",
    ):
        list(
            execute(
                [_Index(0)],
                _never,
                None,
                _never,
                workers=1,
                scheduler=f"tcp://127.0.0.1:{port}",
                connect_timeout=1.0,
            )
        )
    # a hang check (30x the timeout; Dask's own default waits 30 s), not a speed target
    assert time.monotonic() - t0 < 30


@dataclass
class _Index:
    index: int


def _never(*args: object) -> list[dict[str, object]]:
    raise AssertionError("no task runs without a scheduler")


def _certificates(folder: Path) -> dict[str, Path]:
    """A CA and one certificate for 127.0.0.1, signed by it (openssl)."""
    ca_key, ca, key, csr, cert = (
        folder / n for n in ("ca.key", "ca.pem", "k.pem", "r.csr", "c.pem")
    )
    ext = folder / "ext.cnf"
    ext.write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n")
    run = [
        [
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-keyout",
            ca_key,
            "-out",
            ca,
            "-days",
            "1",
            "-subj",
            "/CN=flexsim test CA",
        ],
        [
            "req",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-keyout",
            key,
            "-out",
            csr,
            "-subj",
            "/CN=127.0.0.1",
        ],
        [
            "x509",
            "-req",
            "-in",
            csr,
            "-CA",
            ca,
            "-CAkey",
            ca_key,
            "-CAcreateserial",
            "-out",
            cert,
            "-days",
            "1",
            "-extfile",
            ext,
        ],
    ]
    for args in run:
        subprocess.run(["openssl", *map(str, args)], check=True, capture_output=True)
    both = folder / "both.pem"
    both.write_text(cert.read_text() + key.read_text())
    return {"ca": ca, "cert": cert, "key": key}


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl to make certificates")
def test_study_over_tls_on_loopback(tmp_path: Path) -> None:
    from distributed import LocalCluster, Security

    c = _certificates(tmp_path)
    sec = Security(
        tls_ca_file=str(c["ca"]),
        tls_client_cert=str(c["cert"]),
        tls_client_key=str(c["key"]),
        tls_scheduler_cert=str(c["cert"]),
        tls_scheduler_key=str(c["key"]),
        tls_worker_cert=str(c["cert"]),
        tls_worker_key=str(c["key"]),
        require_encryption=True,
    )
    opts = {
        "n_workers": 1,
        "threads_per_worker": 1,
        "processes": False,
        "protocol": "tls://",
        "host": "127.0.0.1",
        "security": sec,
        "dashboard_address": None,
    }
    with LocalCluster(**opts) as cluster:
        assert cluster.scheduler_address.startswith("tls://")
        table = run_study(
            CONFIG, tmp_path / "tls", scheduler=cluster.scheduler_address, security=sec
        )
        # without the certificates a client cannot join
        with pytest.raises(ValueError, match="needs --tls-ca-file"):
            run_study(CONFIG, tmp_path / "plain", scheduler=cluster.scheduler_address)
    rows = read_rows(table)
    assert len(rows) == 2 and all(r["error"] == "" for r in rows)
    assert json.loads((tmp_path / "tls" / "study.json").read_text())["config"]["seed"] == 3


def test_default_spec_reaches_the_robot() -> None:
    mismatch.check_spec(load_params(), StudyConfig().spec)


def _children(pid: int) -> list[int]:
    out = []
    for stat_file in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat_file.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat_file.parent.name))
    return out


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _rows(table: Path) -> int:
    """Data rows in a study table (0 before it exists)."""
    try:
        return max(0, len(table.read_text().splitlines()) - 1)
    except OSError:
        return 0


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc (Linux)")
def test_ctrl_c_is_one_line_and_workers_die_with_a_killed_parent(tmp_path: Path) -> None:
    import sys
    import time

    # 5000 samples of about 0.25 s each: an interrupt that waited for the queued samples (the
    # process pool's own exit does) would not end within the timeout below
    args = [
        sys.executable,
        "-m",
        "flexsim",
        "mismatch",
        "--samples",
        "5000",
        "--quick",
        "--workers",
        "2",
        "--cases",
        "ptptom_elastic",
    ]
    for sig in (signal.SIGINT, signal.SIGKILL):
        out = tmp_path / sig.name
        table = out / "mismatch" / "table.csv"
        log = tmp_path / f"{sig.name}.err"
        with open(log, "w") as err_file:
            # a runner started in the background (SIGINT ignored, which children inherit) must
            # not turn Ctrl-C into a no-op for the command under test
            proc = subprocess.Popen(
                [*args, "--out", str(out)],
                stdout=subprocess.DEVNULL,
                stderr=err_file,
                preexec_fn=_default_sigint,
            )
        try:
            deadline, workers = time.monotonic() + 180, []
            # interrupted once samples finish, so the test sees that the finished ones stay
            while time.monotonic() < deadline and (len(workers) < 2 or _rows(table) < 2):
                time.sleep(0.5)
                if len(workers) < 2:
                    workers = [
                        c
                        for c in _children(proc.pid)
                        if "spawn_main" in Path(f"/proc/{c}/cmdline").read_text(errors="replace")
                    ]
            assert len(workers) >= 2 and _rows(table) >= 2, "the pool did not start"
            seen = _rows(table)
            proc.send_signal(sig)
            proc.wait(timeout=90)
        finally:
            if proc.poll() is None:
                proc.kill()
        err = log.read_text()
        if sig == signal.SIGINT:
            assert proc.returncode == 130 and "Traceback" not in err, err[-2000:]
            assert err.strip().splitlines()[-1].startswith("flexsim: interrupted"), err[-2000:]
            assert seen <= _rows(table) < 5000
        end = time.monotonic() + 60  # a worker still starting up exits once it has
        while time.monotonic() < end and any(_alive(w) for w in workers):
            time.sleep(0.2)
        assert not any(_alive(w) for w in workers), sig.name
        assert not list(out.rglob(".*.tmp"))
