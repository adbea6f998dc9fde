"""Damaged copies of example-campaign logs and manifests for the reliability suite (issue 10).

A log is read with the mcap reader into a list of :class:`Msg` (file order, JSON payloads
parsed) and written back with ``mcap.writer.Writer`` after a damage function has edited the
list, so every damaged log is a well-formed MCAP file whose *content* is wrong in one known way.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

REPO = Path(__file__).resolve().parents[1]

POSE = "/mocap/pose"
RING1 = "/lateral_line/ring1"
RING2 = "/lateral_line/ring2"


@dataclass
class Msg:
    """One message: topic, MCAP times [ns], parsed JSON payload."""

    topic: str
    log_time: int
    publish_time: int
    obj: dict[str, Any]

    @property
    def t_ns(self) -> int:
        """Sample time from the payload's timestamp [ns]."""
        ts = self.obj["timestamp"]
        return int(ts["sec"]) * 1_000_000_000 + int(ts["nsec"])

    def set_t_ns(self, t_ns: int) -> None:
        """Move the payload timestamp (and the MCAP times) to ``t_ns``."""
        self.obj["timestamp"] = {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}
        self.log_time = self.publish_time = t_ns


@dataclass
class Log:
    """A log in memory: schemas and channels as (name, encoding, data) / (topic, encoding)."""

    schemas: dict[int, tuple[str, str, bytes]]
    channels: dict[str, tuple[int, str]]
    metadata: list[tuple[str, dict[str, str]]]
    messages: list[Msg]

    def __post_init__(self) -> None:
        self._t0 = min(m.t_ns for m in self.messages if m.topic == RING1)

    def t0(self) -> int:
        """First ring1 sample time of the undamaged log [ns]."""
        return self._t0


def read_log(path: Path) -> Log:
    """Read a JSON-encoded MCAP log (file order kept)."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        schemas = {s.id: (s.name, s.encoding, s.data) for s in summary.schemas.values()}
        channels = {c.topic: (c.schema_id, c.message_encoding) for c in summary.channels.values()}
        metadata = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
        messages = [
            Msg(ch.topic, m.log_time, m.publish_time, json.loads(m.data))
            for _s, ch, m in reader.iter_messages(log_time_order=False)
        ]
    return Log(schemas, channels, metadata, messages)


def write_log(log: Log, path: Path, chunk_size: int = 1024 * 1024) -> None:
    """Write ``log`` as a zstd-chunked MCAP file, messages in list order."""
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD, chunk_size=chunk_size)
        w.start(library="llpipe-reliability-tests")
        sid = {old: w.register_schema(n, e, d) for old, (n, e, d) in log.schemas.items()}
        cid = {t: w.register_channel(t, enc, sid[s]) for t, (s, enc) in log.channels.items()}
        for seq, m in enumerate(log.messages):
            data = json.dumps(m.obj, allow_nan=True).encode()
            w.add_message(cid[m.topic], m.log_time, data, m.publish_time, seq)
        for name, md in log.metadata:
            w.add_metadata(name, md)
        w.finish()


def damaged(
    src: Path, dst: Path, damage: Callable[[Log], None], chunk_size: int = 1024 * 1024
) -> Log:
    """Copy log ``src`` to ``dst`` with ``damage`` applied; returns the damaged log."""
    log = read_log(src)
    damage(log)
    write_log(log, dst, chunk_size)
    return log


def in_window(log: Log, m: Msg, a_s: float, b_s: float) -> bool:
    """Message time within [a_s, b_s) seconds of the log's first ring1 sample."""
    t0 = log.t0()
    return t0 + a_s * 1e9 <= m.t_ns < t0 + b_s * 1e9


# ---- damage functions -------------------------------------------------------------------------


def set_quaternions(a_s: float, b_s: float, q: Iterable[float | None]) -> Callable[[Log], None]:
    """Pose orientation := ``q`` for samples in [a_s, b_s) (NaN is written as the ``NaN`` token)."""
    qx, qy, qz, qw = q

    def f(log: Log) -> None:
        for m in log.messages:
            if m.topic == POSE and in_window(log, m, a_s, b_s):
                m.obj["pose"]["orientation"] = {"x": qx, "y": qy, "z": qz, "w": qw}

    return f


def scale_quaternions(a_s: float, b_s: float, factor: float) -> Callable[[Log], None]:
    """Pose orientation scaled by ``factor`` (a slightly non-unit quaternion) in [a_s, b_s)."""

    def f(log: Log) -> None:
        for m in log.messages:
            if m.topic == POSE and in_window(log, m, a_s, b_s):
                o = m.obj["pose"]["orientation"]
                for k in "xyzw":
                    o[k] *= factor

    return f


def drop(topic: str, a_s: float, b_s: float) -> Callable[[Log], None]:
    """Remove every ``topic`` message in [a_s, b_s) (a dropout or a stream that stops)."""

    def f(log: Log) -> None:
        log.messages = [
            m for m in log.messages if not (m.topic == topic and in_window(log, m, a_s, b_s))
        ]

    return f


def reverse_stretch(a_s: float, b_s: float) -> Callable[[Log], None]:
    """Messages of every topic in [a_s, b_s) written in reverse time order (time runs back)."""

    def f(log: Log) -> None:
        idx = [i for i, m in enumerate(log.messages) if in_window(log, m, a_s, b_s)]
        rev = [log.messages[i] for i in reversed(idx)]
        for i, m in zip(idx, rev, strict=True):
            log.messages[i] = m

    return f


def duplicate_every(n: int) -> Callable[[Log], None]:
    """Every n-th message is written twice in a row (a logger that re-sends)."""

    def f(log: Log) -> None:
        out: list[Msg] = []
        for i, m in enumerate(log.messages):
            out.append(m)
            if i % n == 0:
                out.append(Msg(m.topic, m.log_time, m.publish_time, json.loads(json.dumps(m.obj))))
        log.messages = out

    return f


def short_counts(topic: str, at_s: float) -> Callable[[Log], None]:
    """The first ``topic`` message at or after ``at_s`` loses its last count."""

    def f(log: Log) -> None:
        t0 = log.t0()
        m = next(m for m in log.messages if m.topic == topic and m.t_ns >= t0 + at_s * 1e9)
        m.obj["counts"] = m.obj["counts"][:-1]

    return f


def rail_module(topic: str, module: int, code: int) -> Callable[[Log], None]:
    """Module ``module`` (1-based) of ``topic`` reads ``code`` throughout."""

    def f(log: Log) -> None:
        for m in log.messages:
            if m.topic == topic:
                m.obj["counts"][module - 1] = code

    return f


# ---- running the CLI ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Run:
    """A finished CLI call."""

    returncode: int
    stdout: str
    stderr: str

    @property
    def stderr_lines(self) -> list[str]:
        """Non-empty lines of stderr."""
        return [line for line in self.stderr.splitlines() if line.strip()]


def llpipe(
    *args: str | Path,
    module: str = "pipeline",
    wrap: Sequence[str] = (),
    preexec_fn: Callable[[], None] | None = None,
) -> Run:
    """Run ``python -m pipeline ARGS`` (the real CLI, with the worktree on the path), behind
    the command prefix ``wrap`` (e.g. ``setpriv ...``) and ``preexec_fn`` in the child."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    p = subprocess.run(
        [*wrap, sys.executable, "-m", module, *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        cwd=REPO,
        timeout=120,
        preexec_fn=preexec_fn,
    )
    return Run(p.returncode, p.stdout, p.stderr)


def in_mount_namespace(script: str) -> list[str]:
    """A ``wrap`` prefix that runs the command in a private mount namespace after the shell
    ``script`` (mounts made there vanish with the process); see :func:`mount_namespaces`."""
    return ["unshare", "-m", "sh", "-c", script + ' && exec "$@"', "sh"]


def mount_namespaces() -> bool:
    """Whether this machine lets us mount in a private namespace (root with CAP_SYS_ADMIN)."""
    try:
        r = subprocess.run(
            ["unshare", "-m", "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt"],
            capture_output=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0


def tree(folder: Path) -> set[str]:
    """Every path under ``folder`` (relative, hidden temporaries included)."""
    return {str(p.relative_to(folder)) for p in folder.rglob("*")} if folder.exists() else set()


def clock_step_back(at_s: float, by_s: float) -> Callable[[Log], None]:
    """The logger's clock steps back by ``by_s`` at ``at_s``: every later timestamp (all topics)
    is ``by_s`` early, so the next ``by_s`` seconds overlap the ones already logged."""

    def f(log: Log) -> None:
        t_at = log.t0() + int(at_s * 1e9)
        for m in log.messages:
            if m.t_ns >= t_at:
                m.set_t_ns(m.t_ns - int(by_s * 1e9))

    return f


def swap_chunks(data: bytes, i: int, with_indexes: bool) -> bytes:
    """Chunks ``i`` and ``i + 1`` of an MCAP file swapped in its data section (the summary left
    as it was): alone (each chunk's MessageIndex records stay where they were) or together with
    their MessageIndex records, as a logger that writes chunks out of order would (issue 29)."""
    import io

    s = make_reader(io.BytesIO(data)).get_summary()
    assert s is not None
    cis = sorted(s.chunk_indexes, key=lambda ci: ci.chunk_start_offset)
    assert 0 <= i < len(cis) - 1, f"chunk {i} of {len(cis)} has no successor"
    a, b = cis[i], cis[i + 1]
    s1, s2 = int(a.chunk_start_offset), int(b.chunk_start_offset)
    n1, n2 = int(a.chunk_length), int(b.chunk_length)
    if with_indexes:
        e2 = s2 + n2 + int(b.message_index_length)
        return data[:s1] + data[s2:e2] + data[s1:s2] + data[e2:]
    return (
        data[:s1] + data[s2 : s2 + n2] + data[s1 + n1 : s2] + data[s1 : s1 + n1] + data[s2 + n2 :]
    )


def rechunk(src: Path, dst: Path, chunk_size: int) -> None:
    """Copy an MCAP log of any encoding (payloads byte for byte) into chunks of ``chunk_size``."""
    with open(src, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        metadata = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
        msgs = [(ch.topic, m) for _s, ch, m in reader.iter_messages(log_time_order=False)]
    with open(dst, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD, chunk_size=chunk_size)
        w.start(library="llpipe-reliability-tests")
        sid = {
            s.id: w.register_schema(s.name, s.encoding, s.data) for s in summary.schemas.values()
        }
        cid = {
            c.topic: w.register_channel(c.topic, c.message_encoding, sid[c.schema_id])
            for c in summary.channels.values()
        }
        for topic, m in msgs:
            w.add_message(cid[topic], m.log_time, m.data, m.publish_time, m.sequence)
        for name, md in metadata:
            w.add_metadata(name, md)
        w.finish()
