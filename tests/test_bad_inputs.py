"""Every broken input of ``tests/data/bad_inputs.toml`` gives its exit code and a one-line
message naming the file or the value, never a traceback; and no reader ever unpickles."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from flexsim.model.params import models_dir
from flexsim.motion.trajectory import Trajectory, TrajectoryFileError

DATA = Path(__file__).parent / "data" / "bad_inputs.toml"
CASES = tomllib.loads(DATA.read_text())["case"]


def _cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "flexsim", *args],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One good file of each kind, to break."""
    d = tmp_path_factory.mktemp("good")
    poly, run = d / "poly.npz", d / "run.npz"
    assert _cli("plan", "poly", "--duration", "0.5", "--out", str(poly), "-q").returncode == 0
    res = _cli(
        "simulate",
        str(poly),
        "--controller",
        "pd",
        "--plant",
        "reduced",
        "--hold",
        "0.05",
        "--settle",
        "0.05",
        "--out",
        str(run),
        "-q",
    )
    assert res.returncode == 0, res.stderr
    return {
        "poly": poly,
        "runlog": run,
        "params": models_dir() / "elrob.toml",
        "spec": models_dir() / "mismatch.toml",
    }


def _make(spec: dict[str, Any], folder: Path, good: dict[str, Path]) -> None:
    target = folder / spec["path"]
    target.parent.mkdir(parents=True, exist_ok=True)
    if spec.get("folder"):
        target.mkdir(parents=True, exist_ok=True)
        return
    if spec.get("fifo"):  # a reader that opened it would wait for a writer forever
        os.mkfifo(target)
        return
    if "nested" in spec:  # a TOML value of arrays nested that deep
        target.write_text("x = " + "[" * spec["nested"] + "]" * spec["nested"] + "\n")
        return
    if "text" in spec:
        target.write_text(spec["text"])
        return
    if "hex" in spec:
        target.write_bytes(bytes.fromhex(spec["hex"]))
        return
    src = good[spec["from"]]
    if "widen" in spec:  # one value replaced by a list of that many numbers
        old, n = spec["widen"]
        text = src.read_text()
        assert old in text, old
        target.write_text(text.replace(old, "[" + ", ".join(["1.0"] * n) + "]", 1))
        return
    if "replace" in spec:
        old, new = spec["replace"]
        text = src.read_text()
        assert old in text, old
        target.write_text(text.replace(old, new, 1))
        return
    data = src.read_bytes()
    if "cut" in spec:
        target.write_bytes(data[: int(len(data) * spec["cut"])])
        return
    with np.load(src) as npz:
        arrays = dict(npz.items())
    if spec.get("single"):
        with target.open("wb") as f:
            np.save(f, arrays["q_A"])
        return
    if "string_key" in spec:
        arrays[spec["string_key"]] = arrays[spec["string_key"]].astype(str)
    if "object_key" in spec:
        k = spec["object_key"]
        arrays[k] = np.array([object()] * len(arrays[k]), dtype=object)
    if "scale_key" in spec:
        k, factor = spec["scale_key"]
        arrays[k] = arrays[k] * factor
    if "claim" in spec:  # a member whose header claims more rows than it holds
        k, rows = spec["claim"]
        _save_claiming(target, arrays, k, (rows, *arrays[k].shape[1:]))
        return
    if "rows" in spec:  # a member with that many rows (zeros, compressed: a small file)
        k, rows = spec["rows"]
        arrays[k] = np.zeros((rows, *arrays[k].shape[1:]))
        np.savez_compressed(target, **arrays)
        return
    if "rest_for" in spec:  # consistent (at rest), just long
        keep = {k: v for k, v in arrays.items() if k == "meta" or (v.ndim == 2 and k != "chain_u")}
        pose = ("meta", "q_A", "q_M", "Q_M", "Q_A", "tcp")  # the rest are derivatives: zero
        arrays = {
            k: v if k == "meta" else np.stack([v[0], v[0]]) * (k in pose) for k, v in keep.items()
        }
        arrays["t"] = np.array([0.0, spec["rest_for"]])
    np.savez(target, **arrays)


def _save_claiming(
    target: Path, arrays: dict[str, np.ndarray], key: str, shape: tuple[int, ...]
) -> None:
    """``arrays`` as an .npz whose member ``key`` keeps its data under a header of ``shape``."""
    import io
    import zipfile

    with zipfile.ZipFile(target, "w") as z:
        for k, v in arrays.items():
            buf = io.BytesIO()
            if k == key:
                header = {
                    "descr": np.lib.format.dtype_to_descr(v.dtype),
                    "fortran_order": False,
                    "shape": shape,
                }
                np.lib.format.write_array_header_1_0(buf, header)
                buf.write(np.ascontiguousarray(v).tobytes())
            else:
                np.save(buf, v)
            z.writestr(f"{k}.npy", buf.getvalue())


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES, ids=[c["name"] for c in CASES])
def test_bad_input(case: dict[str, Any], good: dict[str, Path], tmp_path: Path) -> None:
    _make(case["make"], tmp_path, good)
    args = [
        a.replace("{dir}", str(tmp_path)).replace("{poly}", str(good["poly"])) for a in case["args"]
    ]
    env = {
        **os.environ,
        **{k: v.replace("{dir}", str(tmp_path)) for k, v in case.get("env", {}).items()},
    }
    res = _cli(*args, env=env)
    assert res.returncode == case["exit"], (res.returncode, res.stderr)
    assert "Traceback" not in res.stderr
    assert re.search(case["message"], res.stderr), res.stderr
    if "absent" in case:  # refused before it started: nothing written there
        assert not (tmp_path / case["absent"]).exists()
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("flexsim: error:")]
    assert len(lines) == 1, res.stderr[:3000]  # one line says what is wrong,
    assert len(lines[0]) <= 2500, lines[0][:3000]  # and a short one


def test_readers_never_unpickle(tmp_path: Path, good: dict[str, Path]) -> None:
    """An object array whose unpickling would run code is refused without being unpickled."""
    marker = tmp_path / "unpickled"

    class Evil:
        def __reduce__(self) -> tuple[Any, ...]:
            return (Path.touch, (marker,))

    with np.load(good["poly"]) as npz:
        arrays = dict(npz.items())
    arrays["meta"] = np.array([Evil()], dtype=object)
    np.savez(tmp_path / "evil.npz", **arrays)
    with pytest.raises(TrajectoryFileError, match="never unpickled"):
        Trajectory.load(tmp_path / "evil.npz")
    assert not marker.exists()
    for mod in ("flexsim/infra/files.py", "flexsim/motion/trajectory.py", "flexsim/sim/runlog.py"):
        src = (Path(__file__).parent.parent / mod).read_text()
        assert not re.search(r"allow_pickle\s*=\s*True|pickle\.load", src), mod
