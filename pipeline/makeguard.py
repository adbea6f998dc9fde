"""What ``make`` needs to survive being killed or run twice at once (docs/reliability.md).

Standard library only: the Makefile runs it with the system ``python3`` (``python3 -S -c
'... from pipeline.makeguard import main ...'``, the interpreter resolved once; ``python3 -m
pipeline.makeguard`` works the same), before the virtual environment exists, once per
recipe: the ``run`` path imports only what the interpreter has built in or nearly (``os``,
``_socket``, ``struct``, ``zlib``, ``marshal``, ``time``; no ``json``, ``pathlib``, ``re``,
``hashlib``, ``socket``, ``contextlib`` or ``runpy``).

``lock LOCKFILE [--sweep DIR ...] [--warm VENV] [--code-hash] -- COMMAND ...``
    Takes an exclusive ``flock`` on ``LOCKFILE`` (waiting, with one message naming the holder,
    when another ``make`` holds it), then cleans up after a killed run (below) and *execs*
    ``COMMAND`` (the real ``make``), which inherits the locked descriptor: the lock is held
    until that make and every recipe it started have ended, and is released by the kernel
    however they end (SIGKILL included). Two ``make all`` on one PROCESSED therefore run one
    after the other; the second finds everything up to date. With ``--warm VENV`` (the
    virtual environment; skipped while ``VENV/bin/llpipe`` does not exist) it first starts the
    warm worker (:mod:`pipeline.warm`) and exports its address in ``LLPIPE_WARM``. With
    ``--code-hash`` it exports ``CODE_HASH`` (:func:`pipeline.codehash.source_hash`; kept when
    the environment sets it), computed while the worker imports: the Makefile's code stamp is
    named after it, and a make that restarts after regenerating its rules keeps its
    environment but not the variables it exported, so make itself would compute it twice.

``run JOURNAL TARGET -- COMMAND ...``
    Runs one recipe's command with a journal entry for ``TARGET`` in the folder ``JOURNAL``,
    then records one line saying what it did and how long it took (:func:`recipe_label`,
    :func:`_say`: progress on a terminal, quiet in logs; the Makefile echoes the full
    command only with ``V=1``). The entry is removed when the
    command ends by itself (whatever its exit status; make then deals with a failure as
    usual) and kept when it was killed by a signal or interrupted. An entry that
    survives means the recipe was killed: its target may be missing, or present while the
    other outputs of a multi-output recipe (a figure's SVG beside its PNG, the tables of
    ``trials``) are not, and make would take it as up to date.

    When ``LLPIPE_WARM`` names a worker and ``COMMAND`` is its ``llpipe``, the command is
    handed to the worker instead of started cold: the client sends its argv, working folder,
    environment, process group and its standard input, output and error (file descriptors over
    a Unix socket), the worker forks a child that already has the pipeline's heavy modules
    imported, the child joins the client's process group (a kill of make's group reaches it),
    runs the command and sends back its exit status; when the client dies the child kills
    itself. The journal works as for a cold command. A worker that is gone or refuses
    before the child has started means a cold start, never a failure.

Cleanup under the lock (``--sweep``): every journalled target is deleted, so make rebuilds it
and whatever else its recipe writes, and the stale temporaries of killed writers below each
``DIR`` are removed (:func:`pipeline.io.atomic.sweep`).
"""

from __future__ import annotations

import _socket  # the C module: socket.py's own imports (enum, selectors) cost a recipe 19 ms
import marshal
import os
import struct
import sys
import time
import zlib


def _entry(journal: str, target: str) -> str:
    """The journal entry of ``target``: named by two 32-bit checksums of its path (hashlib's
    import costs more than a recipe can spare); replay reads the target from the content."""
    b = target.encode()
    return os.path.join(journal, f"{zlib.crc32(b):08x}{zlib.adler32(b):08x}.target")


def replay(journal: os.PathLike[str]) -> list[str]:
    """Delete the targets of recipes that were killed (journal entries left), and the half-made
    entries of guards killed while writing one; return the targets deleted."""
    from pathlib import Path

    journal = Path(journal)
    removed: list[str] = []
    if not journal.is_dir():
        return removed
    for e in sorted(journal.glob("*.target")):
        try:
            target = e.read_text(encoding="utf-8").strip()
        except OSError:
            continue
        if target:
            p = Path(target)
            if p.is_file() or p.is_symlink():
                p.unlink(missing_ok=True)
                removed.append(target)
        e.unlink(missing_ok=True)
    for e in journal.glob("*.tmp"):  # a guard killed before its entry was in place: its
        e.unlink(missing_ok=True)  # recipe had not started, so there is nothing to rebuild
    return removed


def _lock(argv: list[str]) -> int:
    import fcntl
    from pathlib import Path

    if "--" not in argv or argv.index("--") < 1:
        return _usage()
    k = argv.index("--")
    lockfile, opts, command = Path(argv[0]), argv[1:k], argv[k + 1 :]
    warm: str | None = None
    if "--warm" in opts:
        i = opts.index("--warm")
        if i + 1 >= len(opts):
            return _usage()
        warm = opts[i + 1]
        opts = opts[:i] + opts[i + 2 :]
    code_hash = "--code-hash" in opts
    opts = [o for o in opts if o != "--code-hash"]
    roots = opts[1:] if opts[:1] == ["--sweep"] else []
    if not command or (opts and opts[0] != "--sweep"):
        return _usage()
    lockfile.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(lockfile, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
        print(
            f"llpipe: another make (pid {holder}) is running on {lockfile.parent.parent}; "
            f"waiting for it to finish (lock {lockfile})",
            file=sys.stderr,
            flush=True,
        )
        fcntl.flock(fd, fcntl.LOCK_EX)
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    if warm is not None and os.environ.get("LLPIPE_COLD") != "1":
        _start_worker(warm, lockfile)  # first: it imports while the cleanup below runs
    journal = lockfile.parent / "journal"
    (lockfile.parent / BUILT_LOG).unlink(missing_ok=True)
    (lockfile.parent / STARTED).write_text(f"{time.time():.3f}\n")
    for t in replay(journal):
        print(f"llpipe: {t} was being written when make was killed; rebuilding it", file=sys.stderr)
    from pipeline.io.atomic import sweep

    for p in sweep(roots):
        print(f"llpipe: removed the temporary {p} of a writer that was killed", file=sys.stderr)
    if code_hash and not os.environ.get(CODE_HASH_ENV):
        from pipeline.codehash import source_hash

        os.environ[CODE_HASH_ENV] = source_hash()
    os.set_inheritable(fd, True)
    try:
        os.execvp(command[0], command)
    except OSError as err:
        print(f"llpipe: error: cannot run {command[0]}: {err.strerror}", file=sys.stderr)
        return 127


def _stem(path: str) -> str:
    base = path.rstrip("/").rsplit("/", 1)[-1]
    return base.split(".", 1)[0] if not base.startswith(".") else base


def recipe_label(command: list[str], target: str) -> tuple[str, str]:
    """What one recipe line says of a command (docs/cli.md "What make prints"): the stage (the
    word after ``llpipe``) and the thing it works on, with no folder of the machine in it:
    the value of ``--trial`` or ``--name`` (and ``--ring``), else the name of the first
    positional argument (a log, a table), else the name of the target."""
    stage, args = (command[1], command[2:]) if len(command) > 1 else (_stem(command[0]), [])
    opts: dict[str, str] = {}
    positional: list[str] = []
    i = 0
    while i < len(args):
        a = args[i]
        if a.startswith("--"):
            if "=" in a:
                k, v = a.split("=", 1)
                opts[k] = v
            elif i + 1 < len(args) and not args[i + 1].startswith("--"):
                opts[a] = args[i + 1]
                i += 1
            else:
                opts[a] = ""
        else:
            positional.append(a)
        i += 1
    what = opts.get("--trial") or opts.get("--name")
    if not what:
        what = _stem(positional[0]) if positional else _stem(target)
    if opts.get("--ring"):
        what = f"{what} {opts['--ring']}"
    return stage, what


#: environment variable the Makefile sets to its V: ``0`` (the default) sends each command's
#: own standard output (the stage's summary lines) to ``/dev/null``, leaving the line of
#: :func:`_say` and the command's standard error (its warnings and errors); ``1`` passes it
#: through
VERBOSE_ENV = "LLPIPE_V"


def _stdout_fd() -> int:
    """The standard output a recipe's command gets: ``/dev/null`` under the Makefile's default
    ``V=0``, else ours (``V=1``, or a guard run by hand)."""
    if os.environ.get(VERBOSE_ENV) == "0":
        return os.open(os.devnull, os.O_WRONLY)
    return 1


#: beside the journal: the lines of the recipes run under the current lock (one ``O_APPEND``
#: write each, so parallel recipes never interleave), and the time that lock was taken;
#: :mod:`pipeline.make_summary` reads both
BUILT_LOG = "built.log"
STARTED = "started"


def _say(journal: str, command: list[str], target: str, rc: int, seconds: float) -> None:
    """The one line of a recipe (``ingest    trial_pid_low_1     0.4 s``), appended to
    :data:`BUILT_LOG` beside ``journal``. On standard output: on a terminal as progress (each
    line replacing the one before), in a log not at all (the summary counts them), in full
    with ``V=1`` or when the recipe failed; outside make (no :data:`VERBOSE_ENV`) not at all."""
    stage, what = recipe_label(command, target)
    tail = "" if rc == 0 else f"  failed (exit {rc})"
    line = f"{stage:<20}{what:<32}{seconds:6.1f} s{tail}\n"
    mode = os.environ.get(VERBOSE_ENV)
    if mode is None:  # not under make (a guard run by hand, a test): the command's own output
        pass
    elif rc != 0 or mode != "0":
        sys.stdout.write(line)
    elif os.isatty(1):  # progress on a terminal: each line replaces the one before
        sys.stdout.write(f"\033[K{line[:-1]}\r")
    sys.stdout.flush()
    try:
        fd = os.open(
            os.path.join(os.path.dirname(journal), BUILT_LOG),
            os.O_WRONLY | os.O_APPEND | os.O_CREAT,
            0o666,
        )
        os.write(fd, line.encode())
        os.close(fd)
    except OSError:  # the summary then says less; the recipe's own outcome stands
        pass


def _run(argv: list[str]) -> int:
    if len(argv) < 4 or argv[2] != "--":
        return _usage()
    journal, target, command = argv[0], argv[1], argv[3:]
    start = time.monotonic()
    os.makedirs(journal, exist_ok=True)
    entry = _entry(journal, target)
    tmp = f"{entry[: -len('.target')]}.{os.getpid()}.tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(os.path.abspath(target) + "\n")
    os.replace(tmp, entry)
    out = _stdout_fd()  # the guard ends with the command: the kernel closes it then
    status = _run_warm(command, out)
    if status is not None:
        rc, interrupted = status
        if rc < 0 or rc == 130 or interrupted:
            return 130 if rc >= 0 else 128 - rc
        _unlink(entry)
        _say(journal, command, target, rc, time.monotonic() - start)
        return rc
    import subprocess  # only for a cold start

    try:
        proc = subprocess.Popen(command, close_fds=False, stdout=out)
    except OSError as err:
        _unlink(entry)
        print(f"llpipe: error: cannot run {command[0]}: {err.strerror}", file=sys.stderr)
        return 127
    interrupted = False
    while True:
        try:
            rc = proc.wait()
            break
        except KeyboardInterrupt:  # the recipe got the same SIGINT: wait for it to end
            interrupted = True
    if rc < 0 or rc == 130 or interrupted:  # killed or interrupted: keep the entry
        return 130 if rc >= 0 else 128 - rc
    _unlink(entry)
    _say(journal, command, target, rc, time.monotonic() - start)
    return rc


def _unlink(path: str) -> None:
    try:  # noqa: SIM105 (contextlib.suppress: its import costs a recipe 13 ms)
        os.unlink(path)
    except FileNotFoundError:
        pass


# ---- the warm worker's protocol (the worker's side is pipeline/warm.py) -----------------------

#: environment variable holding ``<socket address>\n<the worker's llpipe, resolved>``
WARM_ENV = "LLPIPE_WARM"
#: glibc malloc settings of the warm worker, and so of its children: a fixed mmap threshold
#: (32 MB, the most glibc takes) and no trimming keep freed memory for the next array
#: instead of returning it and faulting in fresh pages (calibrate: 147 k minor page faults
#: and 0.95 s of system time -> 49 k and 0.37 s). A child ends after one command, so the
#: memory it keeps is returned then.
WORKER_MALLOC = {"MALLOC_MMAP_THRESHOLD_": "33554432", "MALLOC_TRIM_THRESHOLD_": "4294967296"}
#: the second socket of a worker (pipeline.warm): every command but ingest
FULL_SUFFIX = "-full"
#: the environment variable ``lock --code-hash`` sets for COMMAND (the Makefile's code stamp)
CODE_HASH_ENV = "CODE_HASH"
#: seconds the lock holder waits for a new worker to listen before going on without it
WARM_START_S = 10.0


def worker_address(lockfile: os.PathLike[str]) -> str:
    """An abstract Unix socket address unique to this lock holder (no file to clean up)."""
    import hashlib

    h = hashlib.sha256(os.path.realpath(lockfile).encode()).hexdigest()[:16]
    return f"\0llpipe-warm-{h}-{os.getpid()}"


def _start_worker(venv: str, lockfile: os.PathLike[str]) -> None:
    """Start ``pipeline.warm`` with the Python of ``venv``, for its ``bin/llpipe``; wait until
    it listens. Any failure leaves the recipes to start cold."""
    import select
    import subprocess
    from pathlib import Path

    script = Path(venv) / "bin" / "llpipe"
    python = script.parent / "python"
    if not script.is_file() or not python.exists():
        return
    address = worker_address(lockfile)
    env = WORKER_MALLOC | os.environ  # the environment's own settings win
    try:
        proc = subprocess.Popen(
            [str(python), "-m", "pipeline.warm", address.encode("unicode_escape").decode()],
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            cwd=Path(__file__).resolve().parents[1],
        )
    except OSError:
        return
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], WARM_START_S)
    line = proc.stdout.readline() if ready else b""
    proc.stdout.close()
    if line.strip() == b"listening":
        os.environ[WARM_ENV] = f"{address.encode('unicode_escape').decode()}\n{script.resolve()}"


def send_message(sock: _socket.socket, payload: bytes, fds: list[int] | None = None) -> None:
    """A length-prefixed message, with ``fds`` passed along (SCM_RIGHTS) when given."""
    head = struct.pack("!Q", len(payload))
    if fds:  # what socket.send_fds does (struct, not array: that imports collections)
        rights = struct.pack(f"{len(fds)}i", *fds)
        sock.sendmsg([head], [(_socket.SOL_SOCKET, _socket.SCM_RIGHTS, rights)])
    else:
        sock.sendall(head)
    sock.sendall(payload)


def _recv_exact(sock: _socket.socket, n: int) -> bytes:
    buf = b""
    while len(buf) < n:
        part = sock.recv(n - len(buf))
        if not part:
            raise ConnectionError("connection closed")
        buf += part
    return buf


def recv_message(sock: _socket.socket, maxfds: int = 0) -> tuple[bytes, list[int]]:
    """The counterpart of :func:`send_message`: the payload and the descriptors received."""
    import socket  # the worker's side: imported there anyway

    assert isinstance(sock, socket.socket)
    head, fds, _, _ = socket.recv_fds(sock, 8, maxfds)
    if len(head) < 8:
        head += _recv_exact(sock, 8 - len(head))
    (n,) = struct.unpack("!Q", head)
    return _recv_exact(sock, n), fds


def _run_warm(command: list[str], out: int = 1) -> tuple[int, bool] | None:
    """Hand ``command`` to the warm worker: ``(exit status, interrupted)`` once it ran (a
    negative status: the child was killed by that signal number, unknown ones as SIGKILL),
    or None when there is no worker for it and the command must start cold. ``out`` is the
    descriptor the command writes its standard output to (:func:`_stdout_fd`)."""
    spec = os.environ.get(WARM_ENV, "")
    address, _, llpipe = spec.partition("\n")
    if not address or not command or os.path.realpath(command[0]) != llpipe:
        return None
    request = {
        "argv": command,
        "cwd": os.getcwd(),
        "env": dict(os.environ),
        "pgid": os.getpgid(0),
    }
    sock = _socket.socket(_socket.AF_UNIX, _socket.SOCK_STREAM)
    name = next((a for a in command[1:] if not a.startswith("-")), None)
    suffix = "" if name == "ingest" else FULL_SUFFIX  # pipeline.warm: two workers
    try:
        sock.connect(address.encode().decode("unicode_escape") + suffix)
        send_message(sock, marshal.dumps(request), [0, out, 2])
        if sock.recv(1) != b"R":  # the child's acknowledgement: it runs from here on
            return None
    except OSError:
        sock.close()
        return None
    interrupted = False
    raw = b""
    while True:
        try:
            while len(raw) < 4:
                part = sock.recv(4 - len(raw))
                if not part:
                    break
                raw += part
            break
        except KeyboardInterrupt:  # the child got the same SIGINT: wait for it to end
            interrupted = True
        except OSError:
            raw = b""
            break
    sock.close()
    if len(raw) < 4:  # the child died without a status: killed
        return -9, interrupted
    (rc,) = struct.unpack("!i", raw)
    return rc, interrupted


def _usage() -> int:
    print(
        "usage: python3 -m pipeline.makeguard lock LOCKFILE [--sweep DIR ...] [--warm VENV]"
        " [--code-hash] -- COMMAND ...\n"
        "       python3 -m pipeline.makeguard run JOURNAL TARGET -- COMMAND ...",
        file=sys.stderr,
    )
    return 2


def main(argv: list[str]) -> int:
    """Entry point (see the module docstring)."""
    if argv[:1] == ["lock"]:
        return _lock(argv[1:])
    if argv[:1] == ["run"]:
        return _run(argv[1:])
    return _usage()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
