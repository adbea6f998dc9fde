"""The warm worker: ``llpipe`` commands started without paying for Python's imports each time.

Started by the outer make's lock holder (the guard's ``lock ... --warm .venv``, see
:mod:`pipeline.makeguard`) as ``python -m pipeline.warm ADDRESS``; it listens on the abstract
Unix sockets ``ADDRESS`` (ingest) and ``ADDRESS`` + ``-full`` (every other command), prints
``listening``, and imports the modules of ingest (:data:`PRELOAD_FIRST`). Then it forks a
second worker that imports those of the other per-log stages too (calibrate, dynamic, forces,
flow: pandas, scipy.special, scipy.signal; and the figures' matplotlib; :data:`PRELOAD`: a flow
child importing scipy.signal and the flow modules itself spent 0.9 s of CPU on them, about half
its run, a figure recipe 0.45 s on matplotlib) and serves the second socket, while the first
serves ingest: make starts with the ingests, so they run from half a second on while the second
worker imports on the other core. Each worker keeps :data:`SPARES` children forked ahead, each
waiting for the request of a ``makeguard run`` client, and forks a new one as each takes a
request; it never runs a command itself, so every child starts from the same state: imported
modules, nothing computed, no thread started by the pipeline (Arrow re-creates its pools after
a fork). numpy's BLAS runs with one thread (:data:`BLAS_THREADS`).

A child (:func:`serve_one`) takes the client's standard input, output and error, working
folder, environment and process group, acknowledges with ``R``, runs ``llpipe`` in-process
(:func:`pipeline.cli.main`) and sends back the exit status as a 4-byte signed integer. A
watcher thread kills the child (SIGKILL) as soon as the client's end of the socket closes, so
a child never outlives the recipe that asked for it. Only the user running the worker may use
it (``SO_PEERCRED``). The workers end within a second of their parent, the make that started
them.

Outputs are the same as a cold start's: the same code runs on the same inputs; only the
import work is shared.
"""

from __future__ import annotations

import contextlib
import gc
import importlib
import json
import marshal
import os
import select
import signal
import socket
import struct
import sys
import threading
import traceback

from pipeline.makeguard import FULL_SUFFIX, recv_message

#: environment variable naming a file for the worker's CPU time at its end (make bench)
STATS_ENV = "LLPIPE_WARM_STATS"

#: the modules an ingest child finds imported (the first stage make runs, the one it runs most)
PRELOAD_FIRST = (
    "pipeline.cli",
    "pipeline.cli.ingest",
    "pipeline.stages.ingest",
    "pipeline.io.provenance",  # imported inside ingest's functions
    "zstandard",  # the MCAP chunks' codec
)
#: the modules a child of any other command finds imported (those of the per-log stages)
PRELOAD = (
    *PRELOAD_FIRST,
    "pipeline.cli.calibrate",
    "pipeline.stages.calibrate",
    "pipeline.cli.dynamic",
    "pipeline.stages.dynamic",
    "pipeline.cli.forces",
    "pipeline.stages.forces",
    "pipeline.estimation.uncertainty",
    "pyarrow.dataset",  # what pyarrow imports on the first read of a Parquet file
    "pyarrow.pandas_compat",
    "scipy.special",  # pipeline.physics.quantiles imports it at the first call
    "pipeline.cli.flow",  # flow runs once per trial, like forces
    "pipeline.stages.flow",
    "scipy.signal",  # the flow's Savitzky-Golay and low-pass filters, imported at their call
    # every figure recipe (calibration pages, robustness, buoyancy, the pressure and trial
    # figures, control-sim): matplotlib and the two backends savefig picks, 0.45 s of CPU each
    "pipeline.report.style",
    "matplotlib.backends.backend_agg",
    "matplotlib.backends.backend_svg",
)


def _exit_code(code: object) -> int:
    """The exit status Python gives ``sys.exit(code)``."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code & 0xFF if code >= 0 else code
    print(code, file=sys.stderr)
    return 1


def _watch(conn: socket.socket) -> None:
    """Kill this child when the client is gone (its end of the socket closed)."""
    try:
        while conn.recv(1):
            pass
    except OSError:
        pass
    os.kill(os.getpid(), signal.SIGKILL)


def _adopt_stdio(fds: list[int]) -> None:
    for target, fd in zip((0, 1, 2), fds, strict=True):
        os.dup2(fd, target)
        os.close(fd)
    enc = sys.stdout.encoding
    sys.stdin = open(0, encoding=enc, closefd=False)  # noqa: SIM115 (lives until exit)
    sys.stdout = open(1, "w", encoding=enc, closefd=False)  # noqa: SIM115
    sys.stderr = open(2, "w", encoding=enc, errors="backslashreplace", buffering=1, closefd=False)  # noqa: SIM115


def serve_one(conn: socket.socket, payload: bytes, fds: list[int]) -> int:
    """Run one client's request (``payload``, with its standard input, output and error
    ``fds``) in this (forked) process; returns the exit status sent."""
    request = marshal.loads(payload)  # a peer of our own user only (SO_PEERCRED)
    if len(fds) != 3:
        return 2
    with contextlib.suppress(OSError):  # a kill of make's process group reaches us
        os.setpgid(0, int(request["pgid"]))
    _adopt_stdio(fds)
    os.chdir(request["cwd"])
    os.environ.clear()
    os.environ.update(request["env"])
    argv = [str(a) for a in request["argv"]]
    sys.argv = argv
    conn.sendall(b"R")
    threading.Thread(target=_watch, args=(conn,), daemon=True).start()
    from pipeline.cli import main

    try:
        main.main(args=argv[1:], prog_name=os.path.basename(argv[0]))
        code = 0
    except SystemExit as err:
        code = _exit_code(err.code)
    except KeyboardInterrupt:
        code = 130
    except BaseException:  # what a cold interpreter does with an uncaught exception
        traceback.print_exc()
        code = 1
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError):
            stream.flush()
    conn.sendall(struct.pack("!i", code))
    return code


def _child(conn: socket.socket, payload: bytes, fds: list[int]) -> None:
    signal.signal(signal.SIGCHLD, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        serve_one(conn, payload, fds)
    except BaseException:  # never fall back into the worker's loop
        os._exit(1)
    os._exit(0)


#: BLAS threads of the worker (and so of its children), unless the environment sets them: make
#: -j already keeps every core busy with recipes, and a second pool per recipe only spins
#: (forces took 40 % less CPU with one; outputs identical)
BLAS_THREADS = "1"


#: seconds a connected client has to send its request
REQUEST_TIMEOUT_S = 5.0


def _listen(address: str) -> socket.socket:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.bind(address)
    sock.listen(64)
    return sock


def serve(address: str) -> None:
    """Listen on ``address`` (ingest) and ``address`` + :data:`FULL_SUFFIX` (every other
    command), preload, serve requests (:func:`_accept_loop`) until the parent ends.

    Two processes: this one imports the modules of ingest (:data:`PRELOAD_FIRST`, about half a
    second) and serves ingest; a fork of it imports the rest (:data:`PRELOAD`, pandas,
    scipy.special, scipy.signal and matplotlib: about two seconds more) and serves the other
    commands.
    make starts with the ingests, so they begin while the second process still imports, each
    on its own core.
    """
    os.environ.setdefault("OPENBLAS_NUM_THREADS", BLAS_THREADS)  # before numpy is imported
    parent = os.getppid()
    listener = _listen(address)
    full = _listen(address + FULL_SUFFIX)  # connections wait in its backlog until it serves
    print("listening", flush=True)
    os.close(1)  # the lock holder's pipe: it stops waiting
    os.open(os.devnull, os.O_WRONLY)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # make's Ctrl-C ends make; we follow it
    for name in PRELOAD_FIRST:
        importlib.import_module(name)
    second = os.fork()
    if second == 0:
        listener.close()
        signal.signal(signal.SIGTERM, _stop)
        try:
            for name in PRELOAD:
                importlib.import_module(name)
            _accept_loop(full, os.getppid())
        except SystemExit:
            pass
        finally:
            _reap(block=True)
            os._exit(0)
    full.close()
    _accept_loop(listener, parent)
    with contextlib.suppress(OSError):  # its CPU time counts in ours once it is reaped
        os.kill(second, signal.SIGTERM)
        os.waitpid(second, 0)
    _reap()
    _write_stats()


#: children forked ahead of the requests, each waiting in ``accept``: make -j2 asks for two at
#: once, and a request then finds its child already forked (the fork of a worker with the
#: heavy modules imported takes about 7 ms, which fell between two recipes)
SPARES = 2


def _accept_loop(listener: socket.socket, parent: int) -> None:
    """Keep :data:`SPARES` children waiting for a request on ``listener`` (:func:`_spare`)
    while ``parent`` is this process's parent; fork a new one as each takes a request."""
    taken_r, taken_w = os.pipe()  # a spare writes its pid here once it has a request
    spares: set[int] = set()
    try:
        while os.getppid() == parent:
            spares -= _reap()
            while len(spares) < SPARES:
                gc.freeze()  # the preloaded objects: no child's collection walks (copies) them
                pid = os.fork()
                if pid == 0:
                    os.close(taken_r)
                    _spare(listener, taken_w, os.getpid())
                spares.add(pid)
            if select.select([taken_r], [], [], 1.0)[0]:
                data = os.read(taken_r, 4096)
                spares -= set(struct.unpack(f"!{len(data) // 4}i", data))
    finally:
        for pid in spares:  # waiting in accept: nothing to finish
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
        os.close(taken_r)
        os.close(taken_w)
    _reap()


def _spare(listener: socket.socket, taken: int, me: int) -> None:
    """A forked child: wait for a request of a client of our own user on ``listener``, tell
    the worker (its pid on ``taken``), serve it (:func:`_child`); end with the worker."""
    worker = os.getppid()
    uid = os.getuid()
    listener.settimeout(1.0)
    try:
        while os.getppid() == worker:
            try:
                conn, _ = listener.accept()
            except (TimeoutError, OSError):
                continue
            creds = conn.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
            if struct.unpack("3i", creds)[1] != uid:
                conn.close()
                continue
            os.write(taken, struct.pack("!i", me))
            listener.close()
            os.close(taken)
            conn.settimeout(REQUEST_TIMEOUT_S)
            try:
                payload, fds = recv_message(conn, maxfds=3)
            except (OSError, struct.error):
                os._exit(1)
            conn.settimeout(None)
            _child(conn, payload, fds)
    except BaseException:  # never fall back into the worker's loop
        os._exit(1)
    os._exit(0)


def _stop(signum: int, frame: object) -> None:
    """The second worker's SIGTERM (from the first, as it ends): stop serving."""
    raise SystemExit(0)


def _reap(block: bool = False) -> set[int]:
    """Collect the children that ended, or with ``block`` all of them once they end (their
    CPU time then counts in :func:`os.times`); the pids collected."""
    done: set[int] = set()
    with contextlib.suppress(ChildProcessError):
        while pid := os.waitpid(-1, 0 if block else os.WNOHANG)[0]:
            done.add(pid)
    return done


def _write_stats() -> None:
    """With ``LLPIPE_WARM_STATS=FILE`` (make bench), the CPU seconds of the worker and its
    children as JSON ``{"cpu_s": ...}``."""
    path = os.environ.get(STATS_ENV)
    if path:
        t = os.times()
        cpu = t.user + t.system + t.children_user + t.children_system
        with open(path, "w", encoding="utf-8") as f:
            json.dump({"cpu_s": cpu}, f)


def main(argv: list[str]) -> int:
    """``python -m pipeline.warm ADDRESS`` (the address with ``\\0`` escaped)."""
    if len(argv) != 1:
        print("usage: python -m pipeline.warm ADDRESS", file=sys.stderr)
        return 2
    serve(argv[0].encode().decode("unicode_escape"))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
