"""A benchmark's child process: its wall time and its own peak RSS. Private (``_``): the bench
runner does not run it as a benchmark."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: Runs a module (``-m NAME ...``) or a script file (``PATH ...``) and, at exit, writes the
#: process's own peak RSS (VmHWM of its address space after exec) to $LLPIPE_BENCH_HWM.
#: ru_maxrss cannot be used: a forked child starts out counting its parent's pages.
_HWM_WRAPPER = """
import atexit, os, runpy, sys
def _hwm():
    with open('/proc/self/status') as f:
        kb = next(line.split()[1] for line in f if line.startswith('VmHWM:'))
    with open(os.environ['LLPIPE_BENCH_HWM'], 'w') as out:
        out.write(kb)
atexit.register(_hwm)
args = sys.argv[1:]
if args[0] == '-m':
    sys.argv = [args[1]] + args[2:]
    runpy.run_module(args[1], run_name='__main__', alter_sys=True)
else:
    sys.argv = args
    runpy.run_path(args[0], run_name='__main__')
"""


def run_child(args: list[str]) -> tuple[float, float]:
    """Run ``python ARGS...``; its wall time [s] and its own peak RSS [MB]."""
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    with tempfile.TemporaryDirectory() as tmp:
        hwm = Path(tmp) / "hwm"
        env["LLPIPE_BENCH_HWM"] = str(hwm)
        t0 = time.perf_counter()
        p = subprocess.run(
            [sys.executable, "-c", _HWM_WRAPPER, *args],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            check=False,
        )
        wall = time.perf_counter() - t0
        if p.returncode != 0:
            raise RuntimeError(f"{args[:3]} failed: {p.stderr.decode().strip()}")
        peak_kb = float(hwm.read_text()) if hwm.exists() else float("nan")
    return wall, peak_kb / 1024.0
