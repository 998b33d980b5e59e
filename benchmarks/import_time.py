"""Start-up cost: ``import uavap`` and ``uavap --version`` as fresh processes.

Each command runs ``REPEATS`` times in a fresh interpreter; the table shows the fastest and
the median wall time, the smallest CPU time (user + system: less sensitive than wall time
to other work on the machine) and which heavy libraries the process loaded (none should
be). ``uavap --version`` is answered by the console script's launcher (``uavap._launch``);
``import uavap.cli`` is what every other command pays before it starts.
Target (architecture issue): both under 0.3 s on the 2-core CI machine.
Run: ``.venv/bin/python benchmarks/import_time.py``.
"""

from __future__ import annotations

import resource
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPEATS = 15
HEAVY = ("casadi", "cvxpy", "numba", "dask", "matplotlib", "scipy")
PROBE = "import sys; print(','.join(m for m in {heavy!r} if m in sys.modules))"


def _uavap_command() -> list[str]:
    script = Path(sys.executable).with_name("uavap")
    found = script if script.exists() else shutil.which("uavap")
    return [str(found), "--version"] if found else [sys.executable, "-m", "uavap.cli",
                                                    "--version"]


def _time(command: list[str]) -> tuple[float, float, float]:
    times, cpu = [], []
    for _ in range(REPEATS):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        started = time.perf_counter()
        subprocess.run(command, check=True, capture_output=True)
        times.append(time.perf_counter() - started)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return min(times), statistics.median(times), min(cpu)


def main() -> None:
    """Print the table."""
    rows = [
        ("python -c pass", [sys.executable, "-c", "pass"], ""),
        ("python -c 'import uavap'", [sys.executable, "-c", "import uavap"],
         "import uavap\n"),
        ("uavap --version", _uavap_command(), "from uavap import _launch\n"
         "_launch.main(['--version'])\n"),
        ("python -c 'import uavap.cli'", [sys.executable, "-c", "import uavap.cli"],
         "import uavap.cli\n"),
    ]
    print(f"{'command':<28} {'best s':>8} {'median s':>9} {'cpu s':>7}  heavy libraries loaded")
    for label, command, code in rows:
        best, median, cpu = _time(command)
        loaded = ""
        if code:
            probe = code + PROBE.format(heavy=HEAVY)
            out = subprocess.run([sys.executable, "-c", probe], check=True, capture_output=True,
                                 text=True).stdout.strip().splitlines()
            loaded = out[-1] if out and out[-1] and "." not in out[-1] else "none"
        print(f"{label:<28} {best:8.3f} {median:9.3f} {cpu:7.3f}  {loaded}")


if __name__ == "__main__":
    main()
