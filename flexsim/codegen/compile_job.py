"""The background compile of :func:`flexsim.codegen.library.compile_in_background`, as its own
process.

``python -m flexsim.codegen.compile_job CC OPT SOURCE TARGET LOCK``: compile SOURCE to a temporary
file beside TARGET, write its checksum (:func:`flexsim.infra.cache.write_checksum`), rename it to
TARGET, and remove SOURCE and LOCK. A failure (or SIGTERM) adds a line to ``TARGET.failed`` instead,
which later runs read to retry a bounded number of times. It imports no CasADi and no MuJoCo (only
:mod:`flexsim.infra.cache`), so it starts in a fraction of a second.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from flexsim.infra.cache import write_checksum

CFLAGS = ("-fPIC", "-shared")


def main(argv: list[str]) -> int:
    cc, opt, source, target, lock = argv
    src, out, lk = Path(source), Path(target), Path(lock)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.build")
    failed = out.with_name(out.name + ".failed")

    def fail(why: str) -> int:
        with failed.open("a") as f:
            f.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} {why}\n")
        tmp.unlink(missing_ok=True)
        lk.unlink(missing_ok=True)
        return 1

    # killed by `kill` (not -9): record the failure so that a later run retries
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(fail("terminated")))
    try:
        res = subprocess.run(
            [cc, opt, *CFLAGS, str(src), "-o", str(tmp), "-lm"], capture_output=True, text=True
        )
    except OSError as e:
        return fail(f"{cc}: {e.strerror or e}")
    if res.returncode != 0:
        return fail(f"{cc} exited {res.returncode}: {res.stderr[-300:].strip()}".replace("\n", " "))
    write_checksum(out, content=tmp)
    os.replace(tmp, out)
    src.unlink(missing_ok=True)
    lk.unlink(missing_ok=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
