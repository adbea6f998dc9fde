"""Fast decoding of ring messages written in the default JSON layout, key for key.

Loggers (``llpipe synth`` among them) write every ring message of a topic with the same keys in
the same order and no white space:
``{"timestamp":{"sec":S,"nsec":N},"counts":[c1,..,cK],"valid":[true,..,true]}``
(docs/ingest.md "Field mapping"). Such a batch holds only integers, so it needs no JSON parser
and no Python object per value: the payloads are joined (one ``\\n`` after each message), and

- the batch with its digits deleted must equal the template's text without values, message
  after message (one C-speed byte comparison): every byte that is not a digit is the layout's;
- the digit runs, every other byte made a space, are read by numpy's integer parser
  (``np.fromstring``); they must be exactly ``2 + K`` per message (no empty value), below
  10^:data:`MAX_DIGITS` (exact in int64 and in float64, so the counts equal the general
  decoder's ``float(int)`` bit for bit) and have as many digits in all as the batch (a leading
  zero, not JSON, would be lost).

Anything else (another key order, white space, ``null`` counts, a false ``valid`` flag, a sign,
a long integer, a time that would overflow, an error to report) makes :func:`decode_ring`
return None, and the caller parses the batch with the general decoder
(:mod:`pipeline.io.mcap_decode`), which gives exactly the values or the error it always gave.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
from typing import Any

import numpy as np
import numpy.typing as npt

IntArray = npt.NDArray[np.int64]
Columns = dict[str, Any]

_DIGITS = b"0123456789"
#: the end of every message in the joined batch
_END = b"\n"
#: longest integer read [digits] (exact in int64 and in float64)
MAX_DIGITS = 15
#: largest ``timestamp.sec`` and ``nsec`` read, so that ``sec * 1e9 + nsec`` fits in int64
_MAX_SEC = 9_000_000_000
_MAX_NSEC = 10**15
_LIMIT = 10**MAX_DIGITS
_POW10 = 10 ** np.arange(MAX_DIGITS + 1, dtype=np.int64)


@lru_cache(maxsize=16)
def skeleton(n_modules: int) -> bytes:
    """One ring message of the default layout without its values (the digits deleted)."""
    counts = ",".join([""] * n_modules)
    flags = ",".join(["true"] * n_modules)
    text = '{"timestamp":{"sec":,"nsec":},"counts":[' + counts + '],"valid":[' + flags + "]}"
    return text.encode("ascii") + _END


#: every byte that is not a digit becomes a space: the values as space-separated integers
_SPACES = bytes(c if c in _DIGITS else ord(" ") for c in range(256))


def _integers(data: bytes, n_values: int, n_digits: int, between: bytes) -> IntArray | None:
    """The ``n_values`` digit runs of ``data`` (``n_digits`` digits in all) as integers; None
    when there are not exactly that many (a value is empty), one is too long, or one has a
    leading zero (not JSON): then the values have fewer digits than ``data``. ``between`` (text
    without digits) is shortened to a space first: less text for the number parser."""
    text = data.replace(between, b" ").translate(_SPACES)
    values = np.fromstring(text, dtype=np.int64, sep=" ")
    if values.size != n_values or int(values.max()) >= _LIMIT:
        return None
    digits = np.maximum(np.searchsorted(_POW10, values, side="right"), 1)
    if int(digits.sum()) != n_digits:
        return None
    return values


def decode_ring(payloads: Sequence[bytes], n_modules: int) -> Columns | None:
    """``{"t_ns", "counts"}`` of ring messages (as :func:`pipeline.io.mcap_decode.decode_json`
    gives them for the default layout), or None when the batch does not follow the layout.

    Args:
        payloads: the JSON messages of one channel (one batch).
        n_modules: the ring's module count K (at least 1).
    """
    n = len(payloads)
    if n == 0 or n_modules < 1:
        return None
    data = _END.join(payloads) + _END
    skel = skeleton(n_modules)
    if data.translate(None, _DIGITS) != skel * n:  # every byte that is not a digit
        return None
    k = 2 + n_modules
    between = skel[skel.index(b"]") :] + skel[: skel.index(b'"sec":') + 6]  # valid .. sec
    values = _integers(data, n * k, len(data) - len(skel) * n, between)
    if values is None:
        return None
    table = values.reshape(n, k)
    sec, nsec = table[:, 0], table[:, 1]
    if int(sec.max()) > _MAX_SEC or int(nsec.max()) >= _MAX_NSEC:
        return None
    return {
        "t_ns": sec * 1_000_000_000 + nsec,
        "counts": table[:, 2:].astype(np.float64),
    }
