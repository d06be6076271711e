"""Robust reader for the CAN logs calibration engineers record.

The main format is the can-utils ``candump -l`` / ``candump -L`` log format::

    (1700000000.123456) vcan0 123#DEADBEEF          classic, 11-bit id
    (1700000000.123457) can0 12345678#0102          classic, 29-bit id (8 hex digits)
    (1700000000.123458) can0 123#R                  remote frame (also ``123#R4``)
    (1700000000.123459) can0 123##1DEADBEEF         CAN FD, flags nibble then data
    (1700000000.123460) can0 20000080#0000000000000000   error frame (CAN_ERR_FLAG)

It is parsed by hand, line by line, because that is about twice as fast as
python-can's :class:`can.CanutilsLogReader` (``tools/bench_log_reader.py``), which
also stops at the first comment or malformed line, and because it lets every
line be accounted for: each one is yielded as a :class:`LogFrame` or counted in
:class:`LogReadStats`
(``frames_read + sum(skipped) - skipped["timestamp_backwards"] == records_read``).
A last line without a line end (candump and python-can end every line with one) is a
line cut short: it is skipped and counted as ``truncated_last_line`` even when what is
left of it parses (a frame cut inside its data can still look well formed).

Time stamps that go back are made monotonic here, once, for every consumer (see
:class:`_Timeline`): a single frame stamped back (the next one is at or after the time
before it) is held at the previous time (a *glitch*); a log that carries on from the
lower time (the next frame is back too) had its clock stepped back, and the rest of the
log is shifted to continue just after the last good time (a *step*). Both are counted
(``timestamp_backwards``, ``timestamps_back``) and listed with their line numbers.
Also accepted, as python-can's CanutilsLogWriter and can-utils' ``canplayer`` do:
a trailing `` R``/`` T`` direction field, ``.`` separators between data bytes
and the ``_<dlc>`` suffix of 8-byte classic frames with a raw DLC of 9..15.

Other formats (``.asc``, ``.blf``, ``.trc``, ``.csv``, ``.db``, ``.mf4`` when
asammdf is installed, and their ``.gz`` variants) are read through
:func:`can.LogReader`; the messages are converted and filtered the same way.
For those, accounting is per message, not per line: python-can's readers skip
lines they do not recognise without telling, and a reader that raises part way
ends the read with :class:`LogFormatError` (frames before it were yielded).
``.log``, ``.log.gz``, any other ``.gz`` and any unknown suffix are read as
candump logs (the content decides whether it is one).
"""

from __future__ import annotations

import gzip
import math
import os
import re
import zlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

__all__ = [
    "LogFrame",
    "LogReadStats",
    "LogFormatError",
    "SKIP_KINDS",
    "read_log",
]

#: Every kind counted in :attr:`LogReadStats.skipped`. ``timestamp_backwards`` is
#: counted for information only: those frames are still yielded, re-timed (glitch or step).
SKIP_KINDS: tuple[str, ...] = (
    "extended_id",
    "can_fd",
    "remote",
    "error_frame",
    "unknown_id",
    "comment",
    "blank",
    "corrupted",
    "truncated_last_line",
    "timestamp_backwards",
)

#: How many corrupted lines (and backwards jumps) are kept with their reasons.
MAX_KEPT = 100
#: A text file where none of the first this many non-comment, non-blank lines
#: parses as a frame is not a CAN log.
PROBE_LINES = 50
#: Bytes looked at to tell text from binary.
SNIFF_BYTES = 64 * 1024

CAN_EFF_MASK = 0x1FFFFFFF
CAN_SFF_MASK = 0x7FF
CAN_ERR_FLAG = 0x20000000
_FD_LENGTHS = frozenset((*range(9), 12, 16, 20, 24, 32, 48, 64))
_HEX = frozenset("0123456789abcdefABCDEF")
_DIRECTIONS = ("R", "T", "r", "t")  # optional 4th field written by python-can
# Suffixes handed to python-can's LogReader (".log" is candump, read here).
_PYTHON_CAN_SUFFIXES = frozenset((".asc", ".blf", ".trc", ".csv", ".db", ".mf4"))
_TEXT_SUFFIXES = frozenset((".asc", ".trc", ".csv"))


@dataclass(frozen=True, slots=True)
class LogFrame:
    """One CAN frame read from a log."""

    timestamp_s: float
    arbitration_id: int
    data: bytes
    channel: str | None
    is_extended_id: bool
    is_fd: bool
    line_no: int | None  # 1-based source line for text logs read here, else None


@dataclass
class LogReadStats:
    """What a :func:`read_log` call did with every line (or message) of the file.

    For candump logs ``records_read`` counts lines and ``corrupted_lines`` holds
    ``(line number, reason)``; for formats read through python-can it counts
    messages and the number is the 1-based message index. The stats object may
    be shared by several calls; counts then add up.
    """

    frames_read: int = 0
    skipped: dict[str, int] = field(default_factory=lambda: dict.fromkeys(SKIP_KINDS, 0))
    corrupted_lines: list[tuple[int, str]] = field(default_factory=list)
    records_read: int = 0
    #: (line number or None, how far back in seconds, "glitch" or "step"), first MAX_KEPT.
    backwards_jumps: list[tuple[int | None, float, str]] = field(default_factory=list)
    #: How the backwards time stamps were handled: held frames, clock steps, largest jump.
    timestamps_back: dict[str, Any] = field(
        default_factory=lambda: {"glitch": 0, "step": 0, "max_back_s": 0.0}
    )
    first_timestamp_s: float | None = None
    last_timestamp_s: float | None = None
    #: {"path": ..., "format": ...} for every file read into these stats.
    sources: list[dict[str, str]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def _corrupt(self, number: int, reason: str) -> None:
        self.skipped["corrupted"] += 1
        if len(self.corrupted_lines) < MAX_KEPT:
            self.corrupted_lines.append((number, reason))

    def _backwards(self, number: int | None, jump_s: float, kind: str) -> None:
        self.skipped["timestamp_backwards"] += 1
        back = self.timestamps_back
        back[kind] += 1
        jump_s = round(jump_s, 9)
        if jump_s > back["max_back_s"]:
            back["max_back_s"] = jump_s
        if len(self.backwards_jumps) < MAX_KEPT:
            self.backwards_jumps.append((number, jump_s, kind))

    def summary(self) -> dict[str, Any]:
        """JSON-serialisable summary, for the ``input`` section of report.json."""
        return {
            "sources": [dict(s) for s in self.sources],
            "records_read": self.records_read,
            "frames_read": self.frames_read,
            "skipped": {k: int(v) for k, v in self.skipped.items()},
            "corrupted_total": self.skipped.get("corrupted", 0),
            "corrupted_lines": [[n, r] for n, r in self.corrupted_lines],
            "corrupted_lines_truncated": self.skipped.get("corrupted", 0)
            > len(self.corrupted_lines),
            "timestamps_back": dict(self.timestamps_back),
            "backwards_jumps": [[n, j, k] for n, j, k in self.backwards_jumps],
            "first_timestamp_s": self.first_timestamp_s,
            "last_timestamp_s": self.last_timestamp_s,
            "warnings": list(self.warnings),
        }


class LogFormatError(Exception):
    """The file is not a CAN log at all, or cannot be read. One-line message naming the file."""


# --------------------------------------------------------------------------- candump parsing


def _show(token: str, limit: int = 40) -> str:
    if len(token) > limit:
        token = token[:limit] + "..."
    return repr(token)


def _parse_id(id_s: str) -> tuple[int, bool, bool] | str:
    """(can_id, is_extended, is_error_frame) or a reason."""
    n = len(id_s)
    if n == 0:
        return "empty CAN id before '#'"
    if not _HEX.issuperset(id_s):
        return f"bad hex in CAN id {_show(id_s)}"
    if n == 3:
        value = int(id_s, 16)
        if value > CAN_SFF_MASK:
            return f"11-bit CAN id {id_s} out of range (max 7FF)"
        return value, False, False
    if n == 8:
        value = int(id_s, 16)
        if value & CAN_ERR_FLAG and not value & 0xC0000000:
            return value & CAN_EFF_MASK, True, True
        if value > CAN_EFF_MASK:
            return f"29-bit CAN id {id_s} out of range (max 1FFFFFFF)"
        return value, True, False
    return f"CAN id {_show(id_s)} has {n} hex digits (must be 3 or 8)"


def _hex_data(s: str, what: str) -> bytes | str:
    if "." in s:  # canplayer/cansend accept '.' between data bytes
        s = s.replace(".", "")
    try:
        return bytes.fromhex(s)
    except ValueError:
        pass
    if _HEX.issuperset(s):
        return f"odd number of hex digits ({len(s)}) in {what}"
    return f"bad hex in {what} {_show(s)}"


def _parse_payload(payload: str) -> tuple[bytes, bool, bool] | str:
    """Slow path for everything but plain classic data: (data, is_fd, is_remote) or a reason."""
    if payload[:1] == "#":  # CAN FD: '#' <flags nibble> <data>
        flags = payload[1:2]
        if not flags or flags not in _HEX:
            return f"bad CAN FD flags nibble in {_show(payload)}"
        data = _hex_data(payload[2:], "CAN FD data")
        if isinstance(data, str):
            return data
        if len(data) not in _FD_LENGTHS:
            return f"invalid CAN FD data length {len(data)}"
        return data, True, False
    if payload[:1] in ("R", "r"):  # remote frame: R, R<dlc 0..8>, optionally _<raw dlc>
        dlc = payload[1:].partition("_")[0]
        if dlc and not (len(dlc) == 1 and "0" <= dlc <= "8"):
            return f"bad remote frame DLC {_show(payload)}"
        return b"", False, True
    raw_dlc = ""
    if "_" in payload:  # 8 data bytes with a raw DLC 9..F: '1122334455667788_C'
        payload, _, raw_dlc = payload.partition("_")
    data = _hex_data(payload, "data")
    if isinstance(data, str):
        return data
    if len(data) > 8:
        return f"{len(data)} data bytes for classic CAN (max 8)"
    if raw_dlc and not (len(data) == 8 and len(raw_dlc) == 1 and raw_dlc in "9ABCDEFabcdef"):
        return f"bad raw DLC suffix '_{raw_dlc}'"
    return data, False, False


# One parsed line: (timestamp, can_id, data, channel, is_extended, is_fd, kind) where kind
# is None for a data frame, "remote" or "error_frame".
_Parsed = tuple[float, int, bytes, str, bool, bool, str | None]


def _parse_fields(parts: list[str], id_cache: dict[str, tuple[int, bool, bool]]) -> _Parsed | str:
    """Parse the whitespace-split fields of one non-blank, non-comment line (or give a reason)."""
    n = len(parts)
    if n != 3:
        if not (n == 4 and parts[3] in _DIRECTIONS):
            return f"expected 3 fields 'timestamp channel frame', got {n}"
    ts_tok, channel, frame = parts[0], parts[1], parts[2]

    if ts_tok[:1] != "(" or ts_tok[-1:] != ")":
        return f"bad timestamp {_show(ts_tok)} (expected '(seconds.micros)')"
    t = ts_tok[1:-1]
    if not (t.isascii() and t.replace(".", "", 1).isdigit()):
        return f"bad timestamp {_show(ts_tok)}"
    ts = float(t)
    if ts == math.inf:
        return f"bad timestamp {_show(ts_tok)} (overflow)"

    id_s, sep, payload = frame.partition("#")
    if not sep:
        return f"missing '#' in frame field {_show(frame)}"
    info = id_cache.get(id_s)
    if info is None:
        parsed_id = _parse_id(id_s)
        if isinstance(parsed_id, str):
            return parsed_id
        info = parsed_id
        if len(id_cache) < 4096:
            id_cache[id_s] = info
    can_id, is_ext, is_err = info

    try:  # fast path: plain classic data
        data = bytes.fromhex(payload)
        is_fd = is_remote = False
    except ValueError:
        data = None
    if data is None or len(data) > 8:
        res = _parse_payload(payload)
        if isinstance(res, str):
            return res
        data, is_fd, is_remote = res

    if is_err:
        if is_fd or is_remote:
            return "error frame with CAN FD or remote payload"
        return ts, can_id, data, channel, True, False, "error_frame"
    return ts, can_id, data, channel, is_ext, is_fd, ("remote" if is_remote else None)


# --------------------------------------------------------------------------- file handling


def _sniff(path: Path, name: str, compressed: bool) -> tuple[bytes, bool]:
    """First SNIFF_BYTES of the (decompressed) file and whether that is the whole file."""
    want = SNIFF_BYTES + 1
    try:
        if compressed:
            chunks: list[bytes] = []
            size = 0
            with gzip.open(path, "rb") as g:
                try:
                    while size < want:
                        piece = g.read1(want - size)
                        if not piece:
                            break
                        chunks.append(piece)
                        size += len(piece)
                except EOFError:  # truncated gzip stream: the reader counts it
                    pass
            data = b"".join(chunks)
        else:
            with open(path, "rb") as f:
                data = f.read(want)
    except FileNotFoundError:
        raise LogFormatError(f"{name}: not a CAN log (file not found)") from None
    except IsADirectoryError:
        raise LogFormatError(f"{name}: not a CAN log (is a directory)") from None
    except gzip.BadGzipFile as exc:
        raise LogFormatError(f"{name}: not a CAN log (not a gzip file: {exc})") from None
    except (OSError, zlib.error) as exc:
        raise LogFormatError(f"{name}: cannot read ({type(exc).__name__}: {exc})") from None
    return data[:SNIFF_BYTES], len(data) <= SNIFF_BYTES


# Control characters other than whitespace, DEL, and what undecodable bytes became.
_ODD_CHARS = re.compile("[\x00-\x08\x0e-\x1f\x7f\ufffd]")


def _encoding(head: bytes) -> str:
    """Text encoding of a log: UTF-8 (BOM tolerated), or UTF-16 when it has a BOM
    (what Windows PowerShell 5 writes for ``candump ... > file``)."""
    return "utf-16" if head[:2] in (b"\xff\xfe", b"\xfe\xff") else "utf-8-sig"


def _binary_reason(text: str) -> str | None:
    """Why the decoded head of a file is not text, or None."""
    if not text:
        return "empty file"
    odd = len(_ODD_CHARS.findall(text))
    if odd > 0.3 * len(text):
        return f"binary data, {100 * odd // len(text)}% non-text bytes"
    return None


def _not_a_log(name: str, content: int, first_error: tuple[int, str] | None, why: str = "") -> str:
    if why:
        return f"{name}: not a CAN log ({why})"
    if content == 0:
        return f"{name}: not a CAN log (no frames, only comment/blank lines)"
    where = f"; line {first_error[0]}: {first_error[1]}" if first_error else ""
    return (
        f"{name}: not a CAN log (none of the first {content} non-comment, non-blank lines "
        f"parses as a candump frame{where})"
    )


def _prescan(name: str, head: bytes, whole: bool, encoding: str) -> None:
    """Refuse a non-log up front, from the sniffed head, so read_log() raises at call time."""
    text = head.decode(encoding, "replace")
    why = _binary_reason(text)
    if why:
        raise LogFormatError(_not_a_log(name, 0, None, why))
    if not whole and "\n" not in text:
        raise LogFormatError(_not_a_log(name, 0, None, "no line break in the first 64 KiB"))
    lines = text.split("\n")
    if not whole:
        lines.pop()  # may be cut in the middle
    cache: dict[str, tuple[int, bool, bool]] = {}
    content = 0
    first_error = None
    for no, line in enumerate(lines, 1):
        parts = line.split()
        if not parts or parts[0][0] in "#;":
            continue
        res = _parse_fields(parts, cache)
        if not isinstance(res, str):
            return
        content += 1
        if first_error is None:
            first_error = (no, res)
        if content >= PROBE_LINES:
            break
    if whole or content >= PROBE_LINES:
        raise LogFormatError(_not_a_log(name, content, first_error))
    # otherwise undecided (very long lines); the reader decides on the way.


# Fast construction of LogFrame (the dataclass' frozen __init__ goes through
# object.__setattr__ per field, which costs twice as much; the result is identical).
_new_object = object.__new__
(
    _set_ts,
    _set_id,
    _set_data,
    _set_channel,
    _set_ext,
    _set_fd,
    _set_line,
) = (getattr(LogFrame, name).__set__ for name in LogFrame.__slots__)


def _frame(
    ts: float,
    can_id: int,
    data: bytes,
    channel: str | None,
    is_ext: bool,
    is_fd: bool,
    line_no: int | None,
) -> LogFrame:
    frame = _new_object(LogFrame)
    _set_ts(frame, ts)
    _set_id(frame, can_id)
    _set_data(frame, data)
    _set_channel(frame, channel)
    _set_ext(frame, is_ext)
    _set_fd(frame, is_fd)
    _set_line(frame, line_no)
    return frame


class _Timeline:
    """Makes the time stamps a reader yields monotonic (non-decreasing), with one frame of
    look-ahead.

    A frame stamped before the last yielded time is held back until the next frame shows
    what happened:

    - the next frame is at or after the last good time: the held frame alone was off (a
      *glitch*, e.g. one stamp written wrong); it is yielded at the last good time.
    - the next frame is back too: the clock was stepped back and the log carries on from
      the lower time (a *step*, e.g. an NTP correction while candump was running). From
      the held frame on, the rest of the log is shifted by one offset so that it continues
      just after the last good time: the held frame is placed one interval of its own
      message after that message's previous frame (exact for periodic traffic), and never
      before the last good time. The log's real time spent during the step is unknown; this
      assumes none was lost.

    A run of back-stamped frames is a step (or several); a back-stamped last frame is a
    glitch. Every case is counted in the stats with its line number and how far back.
    ``last_by_id`` / ``prev_by_id`` (last two yielded times per id) are kept by the reader's
    inline fast path as well, with ``last_ts`` and ``shift`` copied back after each call.
    """

    __slots__ = ("stats", "last_ts", "shift", "held", "last_by_id", "prev_by_id")

    def __init__(self, stats: LogReadStats):
        self.stats = stats
        self.last_ts = -math.inf
        self.shift = 0.0  # added to every raw time stamp from a clock step on
        self.held: LogFrame | None = None
        self.last_by_id: dict[int, float] = {}
        self.prev_by_id: dict[int, float] = {}

    def _emit(self, f: LogFrame, ts: float) -> LogFrame:
        if ts != f.timestamp_s:
            f = _retimed(f, ts)
        stats = self.stats
        if stats.first_timestamp_s is None:
            stats.first_timestamp_s = ts
        stats.last_timestamp_s = ts
        stats.frames_read += 1
        self.last_ts = ts
        can_id = f.arbitration_id
        self.prev_by_id[can_id] = self.last_by_id.get(can_id, ts)
        self.last_by_id[can_id] = ts
        return f

    def take(self, f: LogFrame) -> list[LogFrame]:
        """Frames to yield now, given the next frame (its time already shifted)."""
        out: list[LogFrame] = []
        held = self.held
        ts = f.timestamp_s
        if held is not None:
            self.held = None
            last = self.last_ts
            back = last - held.timestamp_s
            if ts >= last:  # only the held frame was off
                self.stats._backwards(held.line_no, back, "glitch")
                out.append(self._emit(held, last))
            else:  # the log goes on from the lower time: a clock step
                self.stats._backwards(held.line_no, back, "step")
                new = last
                prev_t = self.last_by_id.get(held.arbitration_id)
                if prev_t is not None:
                    interval = prev_t - self.prev_by_id.get(held.arbitration_id, prev_t)
                    new = max(last, prev_t + interval)
                delta = new - held.timestamp_s
                while held.timestamp_s + delta < new:  # float rounding: never before `new`
                    delta = math.nextafter(delta, math.inf)
                self.shift += delta
                out.append(self._emit(held, held.timestamp_s + delta))
                ts += delta
        if ts < self.last_ts:
            self.held = f if ts == f.timestamp_s else _retimed(f, ts)
        else:
            out.append(self._emit(f, ts))
        return out

    def finish(self) -> list[LogFrame]:
        """At the end of the log: a held last frame is a glitch."""
        held = self.held
        if held is None:
            return []
        self.held = None
        self.stats._backwards(held.line_no, self.last_ts - held.timestamp_s, "glitch")
        return [self._emit(held, self.last_ts)]


def _retimed(f: LogFrame, ts: float) -> LogFrame:
    return _frame(ts, f.arbitration_id, f.data, f.channel, f.is_extended_id, f.is_fd, f.line_no)


def _iter_candump(
    name: str,
    opener: Callable[[], IO[str]],
    known_ids: Iterable[int] | None,
    stats: LogReadStats,
    accept_extended: bool,
    accept_fd: bool,
) -> Iterator[LogFrame]:
    skipped = stats.skipped
    for kind in SKIP_KINDS:
        skipped.setdefault(kind, 0)
    known = None if known_ids is None else frozenset(known_ids)

    def classic_kind(can_id: int, is_ext: bool, is_err: bool) -> str | None:
        """Skip kind of a classic data frame on this id (None: yield it)."""
        if is_err:
            return "error_frame"
        if is_ext and not accept_extended:
            return "extended_id"
        if known is not None and can_id not in known:
            return "unknown_id"
        return None

    # id text -> (can_id, is_extended, skip kind for a classic data frame); valid ids only
    fast_ids: dict[str, tuple[int, bool, str | None]] = {}
    parse_ids: dict[str, tuple[int, bool, bool]] = {}
    channels: dict[str, str] = {}
    fromhex = bytes.fromhex
    parse = _parse_fields
    frame = _frame
    inf = math.inf
    decided = False  # has any line parsed as a frame?
    content = 0
    first_error: tuple[int, str] | None = None
    timeline = _Timeline(stats)
    last_ts = timeline.last_ts
    shift = timeline.shift
    holding = False  # timeline.held is not None
    last_by_id = timeline.last_by_id
    prev_by_id = timeline.prev_by_id
    line_no = 0

    def cut_last_line(number: int) -> None:
        skipped["truncated_last_line"] += 1
        stats.warnings.append(f"{name}: last line {number} has no line end (cut short): skipped")

    try:
        f = opener()
    except OSError as exc:
        raise LogFormatError(f"{name}: cannot read ({type(exc).__name__}: {exc})") from None
    with f:
        try:
            for line in f:
                line_no += 1
                stats.records_read += 1
                parts = line.split()
                n = len(parts)

                # Fast path: '(ts) chan id#hexdata' on an id seen before. Must agree with
                # _parse_fields() for every line it accepts.
                if n == 3 or (n == 4 and parts[3] in _DIRECTIONS):
                    ts_tok = parts[0]
                    id_s, sep, payload = parts[2].partition("#")
                    info = fast_ids.get(id_s) if sep else None
                    if info is not None and ts_tok[0] == "(" and ts_tok[-1] == ")":
                        t = ts_tok[1:-1]
                        if t.isascii() and t.replace(".", "", 1).isdigit():
                            try:
                                data = fromhex(payload)
                            except ValueError:
                                data = None
                            ts = float(t)
                            if data is not None and len(data) <= 8 and ts != inf:
                                decided = True
                                can_id, is_ext, kind = info
                                if kind is not None:
                                    skipped[kind] += 1
                                    continue
                                if line[-1] != "\n":  # cut short, however well it parses
                                    cut_last_line(line_no)
                                    continue
                                channel = parts[1]
                                ts += shift
                                if ts < last_ts or holding:
                                    timeline.last_ts = last_ts
                                    yield from timeline.take(
                                        frame(
                                            ts,
                                            can_id,
                                            data,
                                            channels.setdefault(channel, channel),
                                            is_ext,
                                            False,
                                            line_no,
                                        )
                                    )
                                    last_ts, shift = timeline.last_ts, timeline.shift
                                    holding = timeline.held is not None
                                    continue
                                last_ts = ts
                                prev_by_id[can_id] = last_by_id.get(can_id, ts)
                                last_by_id[can_id] = ts
                                if stats.first_timestamp_s is None:
                                    stats.first_timestamp_s = ts
                                stats.last_timestamp_s = ts
                                stats.frames_read += 1
                                yield frame(
                                    ts,
                                    can_id,
                                    data,
                                    channels.setdefault(channel, channel),
                                    is_ext,
                                    False,
                                    line_no,
                                )
                                continue

                # General path.
                if not n:
                    skipped["blank"] += 1
                    continue
                c = parts[0][0]
                if c == "#" or c == ";":
                    skipped["comment"] += 1
                    continue
                res = parse(parts, parse_ids)
                if res.__class__ is str:
                    if line[-1:] != "\n":
                        skipped["truncated_last_line"] += 1
                        reason = f"truncated last line: {res}"
                    else:
                        stats._corrupt(line_no, res)
                        reason = res
                    if not decided:
                        content += 1
                        if first_error is None:
                            first_error = (line_no, reason)
                        if content >= PROBE_LINES:
                            raise LogFormatError(_not_a_log(name, content, first_error))
                    continue
                decided = True
                ts, can_id, data, channel, is_ext, is_fd, kind = res
                if kind is None or kind == "error_frame":
                    id_s = parts[2].partition("#")[0]
                    if id_s not in fast_ids and len(fast_ids) < 4096:
                        fast_ids[id_s] = (
                            can_id,
                            is_ext,
                            classic_kind(can_id, is_ext, kind is not None),
                        )
                if kind is None:
                    if is_fd and not accept_fd:
                        kind = "can_fd"
                    else:
                        kind = classic_kind(can_id, is_ext, False)
                if kind is not None:
                    skipped[kind] += 1
                    continue
                if line[-1] != "\n":  # cut short, however well it parses
                    cut_last_line(line_no)
                    continue
                ts += shift
                timeline.last_ts = last_ts
                yield from timeline.take(
                    frame(
                        ts,
                        can_id,
                        data,
                        channels.setdefault(channel, channel),
                        is_ext,
                        is_fd,
                        line_no,
                    )
                )
                last_ts, shift = timeline.last_ts, timeline.shift
                holding = timeline.held is not None

        except EOFError:  # gzip stream cut short: its partial last line is lost
            skipped["truncated_last_line"] += 1
            stats.warnings.append(f"{name}: compressed stream truncated after line {line_no}")
        except (OSError, zlib.error) as exc:
            raise LogFormatError(
                f"{name}: unreadable after line {line_no} ({type(exc).__name__}: {exc})"
            ) from None
    timeline.last_ts = last_ts
    yield from timeline.finish()
    if not decided:
        raise LogFormatError(_not_a_log(name, content, first_error))


# --------------------------------------------------------------------------- python-can formats


def _iter_python_can(
    name: str,
    reader: Any,
    known_ids: Iterable[int] | None,
    stats: LogReadStats,
    accept_extended: bool,
    accept_fd: bool,
) -> Iterator[LogFrame]:
    skipped = stats.skipped
    for kind in SKIP_KINDS:
        skipped.setdefault(kind, 0)
    known = None if known_ids is None else frozenset(known_ids)
    reader_name = type(reader).__name__
    timeline = _Timeline(stats)
    n = 0
    try:
        with reader:
            for msg in reader:
                n += 1
                stats.records_read += 1
                ts = msg.timestamp
                data = bytes(msg.data or b"")
                can_id = msg.arbitration_id
                if msg.is_error_frame:
                    skipped["error_frame"] += 1
                    continue
                if not math.isfinite(ts):
                    stats._corrupt(n, f"non-finite timestamp {ts!r}")
                    continue
                limit = CAN_EFF_MASK if msg.is_extended_id else CAN_SFF_MASK
                if not 0 <= can_id <= limit:
                    stats._corrupt(n, f"CAN id 0x{can_id:X} out of range")
                    continue
                if msg.is_remote_frame:
                    skipped["remote"] += 1
                    continue
                if msg.is_fd:
                    if len(data) not in _FD_LENGTHS:
                        stats._corrupt(n, f"invalid CAN FD data length {len(data)}")
                        continue
                elif len(data) > 8:
                    stats._corrupt(n, f"{len(data)} data bytes for classic CAN (max 8)")
                    continue
                if msg.is_fd and not accept_fd:
                    skipped["can_fd"] += 1
                    continue
                if msg.is_extended_id and not accept_extended:
                    skipped["extended_id"] += 1
                    continue
                if known is not None and can_id not in known:
                    skipped["unknown_id"] += 1
                    continue
                channel = None if msg.channel is None else str(msg.channel)
                yield from timeline.take(
                    LogFrame(
                        float(ts) + timeline.shift,
                        can_id,
                        data,
                        channel,
                        bool(msg.is_extended_id),
                        bool(msg.is_fd),
                        None,
                    )
                )
            yield from timeline.finish()
    except LogFormatError:
        raise
    except Exception as exc:  # whatever a python-can reader raises on a bad file
        raise LogFormatError(
            f"{name}: unreadable by python-can {reader_name} after {n} messages "
            f"({type(exc).__name__}: {_one_line(exc)})"
        ) from exc
    if n == 0:
        raise LogFormatError(f"{name}: not a CAN log (python-can {reader_name} found no messages)")


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text[:200] if text else "no detail"


# --------------------------------------------------------------------------- entry point


def read_log(
    path: str | os.PathLike[str],
    known_ids: set[int] | None = None,
    stats: LogReadStats | None = None,
    accept_extended: bool = False,
    accept_fd: bool = False,
) -> Iterator[LogFrame]:
    """Iterate over the frames of a CAN log, in file order.

    Frames that are remote, error, CAN FD (unless ``accept_fd``), extended-id (unless
    ``accept_extended``) or whose id is not in ``known_ids`` (when given) are skipped
    and counted in ``stats.skipped`` by kind; corrupted lines are counted and recorded
    with their line number and reason, and reading goes on; a last line without a line end
    is counted as ``truncated_last_line``. The yielded time stamps never go back: a frame
    stamped back is held at the previous time when the log then carries on where it was (a
    glitch), and a log that carries on from the lower time (a clock step back) is shifted
    from there to continue just after the last good time; both are counted as
    ``timestamp_backwards`` and, by kind, in ``stats.timestamps_back``.

    Raises :class:`LogFormatError` for a missing or unreadable file or one that is not
    a CAN log. Missing, binary and plainly-not-a-log files are refused by this call
    itself; a refusal that needs more of the file (or a python-can reader failing part
    way) is raised from the iterator.
    """
    p = Path(path)
    name = str(path)
    if stats is None:
        stats = LogReadStats()
    suffixes = [s.lower() for s in p.suffixes]
    compressed = bool(suffixes) and suffixes[-1] == ".gz"
    inner = suffixes[-2] if compressed and len(suffixes) >= 2 else (suffixes[-1:] or [""])[0]
    if compressed and inner not in _PYTHON_CAN_SUFFIXES:
        inner = ".log"

    if inner in _PYTHON_CAN_SUFFIXES:
        import can

        if not p.exists():
            raise LogFormatError(f"{name}: not a CAN log (file not found)")
        if p.is_dir():
            raise LogFormatError(f"{name}: not a CAN log (is a directory)")
        if inner in _TEXT_SUFFIXES and not compressed:
            head, _ = _sniff(p, name, compressed=False)
            why = _binary_reason(head.decode(_encoding(head), "replace"))
            if why:
                raise LogFormatError(_not_a_log(name, 0, None, why))
        try:
            if compressed:  # (python-can's own .gz support wants exactly two suffixes)
                reader_cls = can.io.MESSAGE_READERS[inner]
                mode = "rt" if inner in _TEXT_SUFFIXES else "rb"
                reader = reader_cls(gzip.open(p, mode))
            else:
                reader = can.LogReader(p)
        except Exception as exc:
            raise LogFormatError(
                f"{name}: cannot be opened by python-can ({type(exc).__name__}: {_one_line(exc)})"
            ) from exc
        stats.sources.append(
            {"path": name, "format": inner.lstrip(".") + (".gz" if compressed else "")}
        )
        return _iter_python_can(name, reader, known_ids, stats, accept_extended, accept_fd)

    head, whole = _sniff(p, name, compressed)
    encoding = _encoding(head)
    _prescan(name, head, whole, encoding)

    def opener() -> IO[str]:
        if compressed:
            return gzip.open(p, "rt", encoding=encoding, errors="replace", newline="\n")
        return open(p, encoding=encoding, errors="replace", newline="\n")

    stats.sources.append({"path": name, "format": "candump" + (".gz" if compressed else "")})
    return _iter_candump(name, opener, known_ids, stats, accept_extended, accept_fd)
