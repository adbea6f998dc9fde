"""A rosbag2 directory as one log: ``metadata.yaml`` and its ``<name>_N.mcap`` split files.

``ros2 bag record`` leaves a directory; a recording split by size or duration holds several
MCAP files. :func:`open_scan` gives, for a file, the :class:`~pipeline.io.mcap_scan.McapScan`
and, for a bag directory, a :class:`BagScan` with the same interface: the split files are
scanned one after the other in time order (by the first message time of each, from its
summary; the ``metadata.yaml`` order when a summary is unreadable), channels of the same
topic, encoding and schema in different files are one channel, and the counts add up. After
the last file ``metadata.yaml`` is checked against what the files hold: the topic set, the
message count per topic and in all (docs/ingest.md "rosbag2 directories"); a disagreement is
one :class:`~pipeline.errors.IngestError` line naming ``<bag>/metadata.yaml``, the topic and
both counts (in recover mode: the damage :meth:`BagScan.first_damage` reports).
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.errors import IngestError
from pipeline.io.mcap_scan import Batch, Channel, Damage, McapScan, ScanTotals, Schema
from pipeline.io.yaml_subset import YamlError, load

METADATA = "metadata.yaml"


def is_bag(path: Path) -> bool:
    """True for a directory holding a rosbag2 ``metadata.yaml``."""
    return path.is_dir() and (path / METADATA).is_file()


@dataclass(frozen=True)
class BagInfo:
    """What ``metadata.yaml`` says.

    Attributes:
        files: the split files in the order listed (relative to the bag directory).
        message_count: messages in all (None when not stated).
        topics: topic -> message count (None where not stated).
    """

    files: tuple[str, ...]
    message_count: int | None
    topics: dict[str, int | None]


def _natural(name: str) -> list[Any]:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name)]


def read_info(bag: Path) -> BagInfo:
    """``metadata.yaml`` of a bag directory.

    Raises:
        IngestError: unreadable, outside the YAML subset, not rosbag2 metadata, not MCAP
            storage, or a listed file that is missing or outside the directory.
    """
    where = f"{bag.name}/{METADATA}"
    try:
        doc = load((bag / METADATA).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as err:
        raise IngestError(f"{where}: cannot read: {err}") from None
    except YamlError as err:
        raise IngestError(f"{where}: {err}") from None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise IngestError(f"{where}: no rosbag2_bagfile_information mapping (not a rosbag2 bag)")
    storage = info.get("storage_identifier", "mcap")
    if storage != "mcap":
        raise IngestError(
            f"{where}: storage_identifier {storage!r}: only MCAP bags are read "
            "(convert with `ros2 bag convert` to storage mcap)"
        )
    if info.get("compression_mode") not in (None, "", "none", "NONE"):
        raise IngestError(
            f"{where}: compression_mode {info['compression_mode']!r}: whole-file compressed "
            "bags are not read (record with MCAP chunk compression instead)"
        )
    listed = info.get("relative_file_paths")
    if listed is None and isinstance(info.get("files"), list):
        listed = [f.get("path") for f in info["files"] if isinstance(f, dict)]
    if listed is None:
        listed = sorted((p.name for p in bag.glob("*.mcap")), key=_natural)
    if not isinstance(listed, list) or not all(isinstance(p, str) and p for p in listed):
        raise IngestError(f"{where}: relative_file_paths: expected a list of file names")
    root = bag.resolve()
    for p in listed:
        full = (bag / p).resolve()
        if root not in full.parents:
            raise IngestError(f"{where}: relative_file_paths: {p!r} leaves the bag directory")
        if not full.is_file():
            raise IngestError(f"{where}: relative_file_paths: {p!r} does not exist")
    if not listed:
        raise IngestError(f"{where}: the bag lists no files")
    topics: dict[str, int | None] = {}
    for i, t in enumerate(info.get("topics_with_message_count") or []):
        meta = t.get("topic_metadata") if isinstance(t, dict) else None
        name = meta.get("name") if isinstance(meta, dict) else None
        if not isinstance(name, str):
            raise IngestError(f"{where}: topics_with_message_count[{i}]: no topic_metadata.name")
        n = t.get("message_count")
        topics[name] = n if isinstance(n, int) and not isinstance(n, bool) else None
    total = info.get("message_count")
    return BagInfo(
        tuple(listed),
        total if isinstance(total, int) and not isinstance(total, bool) else None,
        topics,
    )


def _start_time(path: Path) -> int | None:
    """First message time of an MCAP file from its summary [ns] (None when unreadable)."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            s = make_reader(f).get_summary()
    except Exception:  # a damaged summary: the scan reports the damage
        return None
    if s is None or s.statistics is None or not s.statistics.message_count:
        return None
    return int(s.statistics.message_start_time)


class BagScan(ScanTotals):
    """The scan of a bag directory's split files as one log (module docstring); the attributes
    and methods :mod:`pipeline.stages.ingest` and :mod:`pipeline.stages.ingest.inspect` use of
    :class:`~pipeline.io.mcap_scan.McapScan`.

    Raises:
        IngestError: from :func:`read_info`; while iterating, a damaged split file (strict
            mode, naming it) or ``metadata.yaml`` disagreeing with the files.
    """

    def __init__(self, path: str | Path, recover: bool = False) -> None:
        self.path = Path(path)
        self.recover = recover
        self.info = read_info(self.path)
        starts = [(_start_time(self.path / f), i, f) for i, f in enumerate(self.info.files)]
        known = sorted((t, i, f) for t, i, f in starts if t is not None)
        unknown = [(t, i, f) for t, i, f in starts if t is None]
        order = [f for _t, _i, f in sorted(known + unknown, key=lambda x: x[1])]
        if len(known) == len(starts):
            order = [f for _t, _i, f in known]
        #: the split files in the order read
        self.files = tuple(order)
        self.channels: dict[int, Channel] = {}
        self.schemas: dict[int, Schema] = {}
        self.n_messages = 0
        self.n_chunks_dropped = 0
        self.dropped_offsets: list[int] = []
        self.damage: Damage | None = None
        self.undefined_use: Damage | None = None
        self.summary_message_count: int | None = None
        self.summary_channel_counts: dict[int, int] | None = None
        self.channel_counts: dict[int, int] = {}
        self.size = sum((self.path / f).stat().st_size for f in self.files)
        self._firsts: list[Damage] = []
        self._ids: dict[tuple[str, str, str, str, bytes], int] = {}

    def first_damage(self) -> Damage | None:
        """The first thing a strict scan of the bag refuses (None for an intact bag)."""
        return self._firsts[0] if self._firsts else None

    def _global(self, ch: Channel) -> int:
        s = ch.schema
        key = (
            ch.topic,
            ch.message_encoding,
            s.name if s else "",
            s.encoding if s else "",
            s.data if s else b"",
        )
        if key not in self._ids:
            gid = len(self._ids) + 1
            self._ids[key] = gid
            self.channels[gid] = Channel(gid, ch.topic, ch.message_encoding, s)
        return self._ids[key]

    def _named(self, file: str, d: Damage) -> Damage:
        return Damage(d.offset, d.size, f"{file}: {d.what}")

    def __iter__(self) -> Iterator[Batch]:
        summary_total: int | None = 0
        summary_by: dict[int, int] | None = {}
        for f in self.files:
            scan = McapScan(self.path / f, recover=self.recover)
            for batch in scan:
                out = Batch()
                for cid, entry in batch.messages.items():
                    out.messages[self._global(scan.channels[cid])] = entry
                yield out
            remap = {cid: self._global(ch) for cid, ch in scan.channels.items()}
            self.n_messages += scan.n_messages
            for cid, n in scan.channel_counts.items():
                g = remap[cid]
                self.channel_counts[g] = self.channel_counts.get(g, 0) + n
            self.n_chunks_dropped += scan.n_chunks_dropped
            self.dropped_offsets += scan.dropped_offsets
            if scan.damage is not None and self.damage is None:
                self.damage = self._named(f, scan.damage)
            if scan.undefined_use is not None and self.undefined_use is None:
                self.undefined_use = self._named(f, scan.undefined_use)
            first = scan.first_damage()
            if first is not None:
                self._firsts.append(self._named(f, first))
            if scan.summary_message_count is None or summary_total is None:
                summary_total = None
            else:
                summary_total += scan.summary_message_count
            if scan.summary_channel_counts is None or summary_by is None:
                summary_by = None
            else:
                for cid, n in scan.summary_channel_counts.items():
                    if cid in remap:
                        summary_by[remap[cid]] = summary_by.get(remap[cid], 0) + n
        self.summary_message_count = summary_total
        self.summary_channel_counts = summary_by
        self._check_metadata()

    def _check_metadata(self) -> None:
        """``metadata.yaml`` against the files: topics, per-topic and total message counts."""
        where = f"{self.path.name}/{METADATA}"
        held: dict[str, int] = {}
        for gid, ch in self.channels.items():
            held[ch.topic] = held.get(ch.topic, 0) + self.channel_counts.get(gid, 0)
        listed = self.info.topics
        what = None
        extra = sorted(set(held) - set(listed))
        missing = sorted(set(listed) - set(held))
        if listed and extra:
            what = f"the files hold topic {extra[0]} ({held[extra[0]]} messages), not listed"
        elif missing:
            what = f"topic {missing[0]} is listed but no file holds it"
        else:
            for t, n in sorted(listed.items()):
                if n is not None and n != held[t]:
                    what = f"topic {t}: {n} messages listed, the files hold {held[t]}"
                    break
        total = self.info.message_count
        if what is None and total is not None and total != self.n_messages:
            what = f"message_count {total} listed, the files hold {self.n_messages}"
        if what is None:
            return
        if not self.recover:
            raise IngestError(f"{where}: {what}")
        self._firsts.append(Damage(0, self.size, f"{METADATA}: {what}"))


def open_scan(path: str | Path, recover: bool = False) -> McapScan | BagScan:
    """The scan of a log: a bag directory (:class:`BagScan`) or an MCAP file."""
    path = Path(path)
    if path.is_dir():
        if not is_bag(path):
            raise IngestError(f"{path.name}: a directory without {METADATA} (not a rosbag2 bag)")
        return BagScan(path, recover)
    return McapScan(path, recover)


def log_files(path: Path) -> list[Path]:
    """The files a log is made of: the file itself, or a bag's ``metadata.yaml`` and the split
    files it lists (the directory itself when its metadata cannot be read: ingest says why)."""
    if not path.is_dir():
        return [path]
    try:
        return [path / METADATA, *(path / f for f in read_info(path).files)]
    except IngestError:
        return [path]


def log_sha256(path: Path) -> str:
    """SHA-256 of a log: of the file, or of a bag's ``metadata.yaml`` and split files (each
    file's name and digest, in the order read)."""
    from pipeline.io.provenance import file_sha256

    if not path.is_dir():
        return file_sha256(path)
    h = hashlib.sha256()
    for f in (METADATA, *BagScan(path).files):
        h.update(f"{f}\0{file_sha256(path / f)}\n".encode())
    return h.hexdigest()
