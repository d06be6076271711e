"""Tests for tcu.logs.log_reader: a robust reader of recorded CAN logs."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import can
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from tcu.logs.log_reader import (
    MAX_KEPT,
    PROBE_LINES,
    SKIP_KINDS,
    LogFormatError,
    LogFrame,
    LogReadStats,
    read_log,
)

T0 = 1_700_000_000.0


def _write(path: Path, text: str | bytes) -> Path:
    if isinstance(text, str):
        text = text.encode()
    path.write_bytes(text)
    return path


def _read(path: Path, **kw) -> tuple[list[LogFrame], LogReadStats]:
    stats = LogReadStats()
    frames = list(read_log(path, stats=stats, **kw))
    return frames, stats


def _counts(**nonzero: int) -> dict[str, int]:
    counts = dict.fromkeys(SKIP_KINDS, 0)
    counts.update(nonzero)
    return counts


def _accounted(stats: LogReadStats) -> int:
    """Every record is yielded or counted exactly once (timestamp_backwards is extra)."""
    skipped = sum(v for k, v in stats.skipped.items() if k != "timestamp_backwards")
    return stats.frames_read + skipped


# --------------------------------------------------------------------------- the mangled log

# (line, expected) where expected is "frame" or a skip kind or ("corrupted", reason part).
MANGLED: list[tuple[str, object]] = [
    ("# candump -l log, bench run 3", "comment"),
    ("; another comment style", "comment"),
    ("", "blank"),
    ("   \t ", "blank"),
    ("(1700000000.000100) vcan0 123#DEADBEEF", "frame"),  # 5
    ("(1700000000.000200) vcan0 0C8#", "frame"),  # zero-length data
    ("(1700000000.000300) vcan0 1f0#deadbeef00112233", "frame"),  # lowercase
    ("(1700000000.000400) vcan0 12345678#0102", "extended_id"),
    ("(1700000000.000500) vcan0 123#R", "remote"),
    ("(1700000000.000600) vcan0 123#R4", "remote"),  # 10
    ("(1700000000.000700) vcan0 123##1DEADBEEF", "can_fd"),
    ("(1700000000.000800) vcan0 20000080#0000000000000000", "error_frame"),
    ("(1700000000.000900) vcan0 456#00", "unknown_id"),
    ("(1700000000.001000) vcan0 123#DEADBEEG", ("corrupted", "bad hex in data")),
    ("(1700000000.001100) vcan0 123#ABC", ("corrupted", "odd number of hex digits")),  # 15
    ("(1700000000.001200) vcan0 123DEADBEEF", ("corrupted", "missing '#'")),
    ("hello world, this is not a frame", ("corrupted", "expected 3 fields")),
    ("(1700000000.001300) vcan0 FFF#00", ("corrupted", "out of range")),
    ("(1700000000.001400) vcan0 40000000#00", ("corrupted", "out of range")),
    ("(1700000000.001500) vcan0 123#00112233445566778899", ("corrupted", "10 data bytes")),  # 20
    ("(17000abc.001600) vcan0 123#00", ("corrupted", "bad timestamp")),
    ("(nan) vcan0 123#00", ("corrupted", "bad timestamp")),
    ("1700000000.001700 vcan0 123#00", ("corrupted", "bad timestamp")),
    ("(1700000000.001800) vcan0 1234#00", ("corrupted", "4 hex digits")),
    ("(1700000000.001900) vcan0 123##G00", ("corrupted", "CAN FD flags")),  # 25
    ("(1700000000.002000) vcan0 123##1001122334455667788", ("corrupted", "CAN FD data length 9")),
    ("(1700000000.002100) vcan0 123#R9", ("corrupted", "remote frame DLC")),
    ("(1700000000.002200) vcan0 123#00 extra junk", ("corrupted", "expected 3 fields")),
    ("(1700000000.002300) vcan0 123#0011 R", "frame"),  # python-can writer's direction field
    ("(1700000000.002400) vcan0 123#00.11.22", "frame"),  # cansend-style dots
    ("\x00\x00\xff\xfe garbage \x07", ("corrupted", "bad timestamp")),  # 31
    ("(1700000000.000050) can1 0C8#AA", "frame"),  # goes backwards
    ("(1700000000.002500) vcan0 0C8#0102030405060708_C", "frame"),  # raw DLC 12
    ("(1700000000.002600) vcan0 123#DEADBEEF", "frame"),
]
KNOWN = {0x123, 0x0C8, 0x1F0}


@pytest.fixture
def mangled(tmp_path: Path) -> Path:
    body = "\n".join(line for line, _ in MANGLED) + "\n"
    return _write(tmp_path / "mangled.log", body.encode("utf-8", "surrogateescape"))


def _expected_counts(entries: list[tuple[str, object]]) -> dict[str, int]:
    counts = dict.fromkeys(SKIP_KINDS, 0)
    for _, exp in entries:
        if isinstance(exp, tuple):
            counts["corrupted"] += 1
        elif exp != "frame":
            counts[exp] += 1
    return counts


def test_mangled_log_exact_counts_and_line_numbers(mangled: Path) -> None:
    frames, stats = _read(mangled, known_ids=KNOWN)

    expected = _expected_counts(MANGLED)
    expected["timestamp_backwards"] = 1
    assert stats.skipped == expected
    assert stats.skipped["corrupted"] == 16
    assert stats.frames_read == len(frames) == 8
    assert stats.records_read == len(MANGLED)
    assert _accounted(stats) == len(MANGLED)

    want_corrupt = [
        (no, exp[1]) for no, (_, exp) in enumerate(MANGLED, 1) if isinstance(exp, tuple)
    ]
    assert [n for n, _ in stats.corrupted_lines] == [n for n, _ in want_corrupt]
    for (_, reason), (_, part) in zip(stats.corrupted_lines, want_corrupt, strict=True):
        assert part in reason

    want_frames = [no for no, (_, exp) in enumerate(MANGLED, 1) if exp == "frame"]
    assert [f.line_no for f in frames] == want_frames
    assert frames[0] == LogFrame(
        T0 + 0.0001, 0x123, bytes.fromhex("DEADBEEF"), "vcan0", False, False, 5
    )
    assert frames[1].data == b"" and frames[1].arbitration_id == 0x0C8
    assert frames[2].data == bytes.fromhex("deadbeef00112233")
    by_line = {f.line_no: f for f in frames}
    assert by_line[29].data == b"\x00\x11"
    assert by_line[30].data == b"\x00\x11\x22"
    assert by_line[32].channel == "can1" and by_line[32].data == b"\xaa"
    assert by_line[33].data == bytes(range(1, 9))
    # file order is kept; line 32 goes back in time and line 33 carries on where line 30
    # was: a glitch, held at the previous time
    assert frames[5].line_no == 32 and frames[5].timestamp_s == frames[4].timestamp_s
    assert [(n, k) for n, _, k in stats.backwards_jumps] == [(32, "glitch")]
    assert stats.backwards_jumps[0][1] == pytest.approx(0.00235, abs=1e-6)
    assert stats.timestamps_back["glitch"] == 1 and stats.timestamps_back["step"] == 0
    times = [f.timestamp_s for f in frames]
    assert times == sorted(times)
    assert stats.first_timestamp_s == frames[0].timestamp_s
    assert stats.last_timestamp_s == frames[-1].timestamp_s


def test_accept_flags_and_no_known_ids(mangled: Path) -> None:
    frames, stats = _read(mangled, accept_extended=True, accept_fd=True)
    kinds = {(f.is_extended_id, f.is_fd) for f in frames}
    assert (True, False) in kinds and (False, True) in kinds
    ext = next(f for f in frames if f.is_extended_id)
    assert ext.arbitration_id == 0x12345678 and ext.data == b"\x01\x02"
    fd = next(f for f in frames if f.is_fd)
    assert fd.arbitration_id == 0x123 and fd.data == bytes.fromhex("DEADBEEF")
    assert stats.skipped["unknown_id"] == 0  # no known_ids: every id is wanted
    assert stats.skipped["extended_id"] == stats.skipped["can_fd"] == 0
    assert stats.skipped["remote"] == 2 and stats.skipped["error_frame"] == 1
    assert stats.frames_read == 11
    assert _accounted(stats) == len(MANGLED)


def test_summary_is_json_serialisable(mangled: Path) -> None:
    _, stats = _read(mangled, known_ids=KNOWN)
    summary = json.loads(json.dumps(stats.summary()))
    assert summary["frames_read"] == 8
    assert summary["skipped"]["corrupted"] == summary["corrupted_total"] == 16
    assert summary["corrupted_lines"][0] == [14, stats.corrupted_lines[0][1]]
    assert summary["sources"] == [{"path": str(mangled), "format": "candump"}]
    assert summary["corrupted_lines_truncated"] is False


def test_corrupted_reasons_kept_for_first_100_but_all_counted(tmp_path: Path) -> None:
    lines = [f"({T0:.6f}) can0 123#00"] + [f"({T0:.6f}) can0 123#XY{i}" for i in range(250)]
    path = _write(tmp_path / "many.log", "\n".join(lines) + "\n")
    frames, stats = _read(path)
    assert len(frames) == 1
    assert stats.skipped["corrupted"] == 250
    assert len(stats.corrupted_lines) == MAX_KEPT == 100
    assert stats.corrupted_lines[0][0] == 2 and stats.corrupted_lines[-1][0] == 101
    assert stats.summary()["corrupted_lines_truncated"] is True


def test_read_is_lazy_and_stats_are_live(mangled: Path) -> None:
    stats = LogReadStats()
    it = read_log(mangled, known_ids=KNOWN, stats=stats)
    first = next(it)
    assert first.line_no == 5 and stats.frames_read == 1
    assert stats.skipped["comment"] == 2 and stats.skipped["corrupted"] == 0
    it.close()


# --------------------------------------------------------------------------- truncation


def test_truncated_last_line_is_not_corrupted(tmp_path: Path) -> None:
    text = (
        f"({T0:.6f}) can0 123#0011\n"
        f"({T0 + 0.001:.6f}) can0 123#00112233\n"
        f"({T0 + 0.002:.6f}) can0 12"  # cut short, no newline
    )
    frames, stats = _read(_write(tmp_path / "cut.log", text))
    assert [f.line_no for f in frames] == [1, 2]
    assert stats.skipped == _counts(truncated_last_line=1)
    assert stats.corrupted_lines == []
    assert _accounted(stats) == 3


def test_cut_timestamp_in_last_line_is_truncation(tmp_path: Path) -> None:
    frames, stats = _read(_write(tmp_path / "cut.log", f"({T0:.6f}) can0 123#00\n(17000"))
    assert len(frames) == 1 and stats.skipped == _counts(truncated_last_line=1)


def test_last_line_without_newline_is_truncated_even_when_it_parses(tmp_path: Path) -> None:
    # candump and python-can end every line with a newline: a last line without one was cut,
    # here inside its data after an even number of hex digits (it would parse as 2 bytes)
    text = f"({T0:.6f}) can0 123#0011\n({T0 + 0.001:.6f}) can0 123#DEAD"
    frames, stats = _read(_write(tmp_path / "nonl.log", text))
    assert [(f.line_no, f.data) for f in frames] == [(1, b"\x00\x11")]
    assert stats.skipped == _counts(truncated_last_line=1)
    assert _accounted(stats) == 2
    assert any("line 2" in w for w in stats.warnings)
    # the same through the general path (first sight of the id) and for a gzip file
    text = f"({T0:.6f}) can0 123#0011\n({T0 + 0.001:.6f}) can0 0C8#DEADBEEF"
    frames, stats = _read(_write(tmp_path / "nonl2.log", text))
    assert len(frames) == 1 and stats.skipped == _counts(truncated_last_line=1)
    gz = tmp_path / "nonl.log.gz"
    gz.write_bytes(gzip.compress(text.encode()))
    frames, stats = _read(gz)
    assert len(frames) == 1 and stats.skipped == _counts(truncated_last_line=1)


# --------------------------------------------------------------------------- time going back


def _log(rows: list[tuple[float, int]]) -> str:
    return "".join(f"({t:.6f}) can0 {i:03X}#00\n" for t, i in rows)


def _periodic(t_from: float, t_to: float, ids=(0x100, 0x110, 0x300)) -> list[tuple[float, int]]:
    rows = []
    k = round(t_from / 0.01)
    while k * 0.01 < t_to - 1e-9:
        rows += [(T0 + k * 0.01, i) for i in ids]
        k += 1
    return rows


def test_single_frame_stamped_back_is_held_at_the_previous_time(tmp_path: Path) -> None:
    rows = _periodic(0.0, 1.0)
    n = 39  # the first frame of a cycle (0x100 at 0.13 s) stamped 5 s back
    rows[n] = (rows[n][0] - 5.0, rows[n][1])
    frames, stats = _read(_write(tmp_path / "glitch.log", _log(rows)))
    assert len(frames) == len(rows)
    assert frames[n].timestamp_s == frames[n - 1].timestamp_s == pytest.approx(T0 + 0.12, abs=1e-6)
    assert [f.timestamp_s for f in frames[n + 1 :]] == [t for t, _ in rows[n + 1 :]]
    assert stats.timestamps_back == {"glitch": 1, "step": 0, "max_back_s": pytest.approx(4.99)}
    assert stats.backwards_jumps == [(n + 1, pytest.approx(4.99), "glitch")]
    assert stats.skipped["timestamp_backwards"] == 1
    summary = json.loads(json.dumps(stats.summary()))
    assert summary["timestamps_back"]["glitch"] == 1


@pytest.mark.parametrize("at", [39, 40])  # at a cycle's start, inside a cycle
def test_clock_step_back_shifts_the_rest_to_continue_after_the_last_good_time(
    tmp_path: Path, at: int
) -> None:
    clean = _periodic(0.0, 1.0)
    rows = clean[:at] + [(t - 5.0, i) for t, i in clean[at:]]
    frames, stats = _read(_write(tmp_path / "step.log", _log(rows)))
    # each message keeps its rhythm: the shifted rest lands where the clean log had it
    got = [f.timestamp_s for f in frames]
    assert got == pytest.approx([t for t, _ in clean], abs=1e-6)
    assert got == sorted(got)
    assert stats.timestamps_back == {
        "glitch": 0,
        "step": 1,
        "max_back_s": pytest.approx(5.0, abs=0.011),
    }
    assert [(n, k) for n, _, k in stats.backwards_jumps] == [(at + 1, "step")]
    assert stats.last_timestamp_s == pytest.approx(clean[-1][0])


def test_several_steps_and_a_glitched_last_frame(tmp_path: Path) -> None:
    clean = _periodic(0.0, 1.0)
    rows = (
        clean[:30] + [(t - 2.0, i) for t, i in clean[30:60]] + [(t - 3.0, i) for t, i in clean[60:]]
    )
    rows[-1] = (rows[-1][0] - 10.0, rows[-1][1])
    frames, stats = _read(_write(tmp_path / "steps.log", _log(rows)))
    got = [f.timestamp_s for f in frames]
    assert got == sorted(got) and len(got) == len(rows)
    assert got[:-1] == pytest.approx([t for t, _ in clean[:-1]], abs=1e-6)
    assert got[-1] == got[-2]
    assert stats.timestamps_back["step"] == 2 and stats.timestamps_back["glitch"] == 1
    assert [k for _, _, k in stats.backwards_jumps] == ["step", "step", "glitch"]


def test_time_going_back_in_a_python_can_format(tmp_path: Path) -> None:
    clean = _periodic(0.0, 0.3)
    rows = clean[:12] + [(t - 5.0, i) for t, i in clean[12:]]
    path = tmp_path / "step.csv"
    with can.CSVWriter(path) as w:
        for t, i in rows:
            w.on_message_received(
                can.Message(timestamp=t, arbitration_id=i, data=b"\0", is_extended_id=False)
            )
    frames, stats = _read(path)
    got = [f.timestamp_s for f in frames]
    assert got == sorted(got) and stats.timestamps_back["step"] == 1
    assert got[-1] - got[0] == pytest.approx(clean[-1][0] - clean[0][0], abs=1e-3)


def test_bad_line_in_the_middle_without_newline_is_impossible_but_crlf_is_fine(
    tmp_path: Path,
) -> None:
    text = f"({T0:.6f}) can0 123#0011\r\n({T0:.6f}) can0 123#zz\r\n({T0:.6f}) can0 123#22\r\n"
    frames, stats = _read(_write(tmp_path / "crlf.log", text))
    assert [f.line_no for f in frames] == [1, 3]
    assert stats.corrupted_lines[0][0] == 2 and stats.skipped["truncated_last_line"] == 0


# --------------------------------------------------------------------------- not a log


def _assert_refused(exc: pytest.ExceptionInfo[LogFormatError], path: Path, why: str) -> None:
    msg = str(exc.value)
    assert msg.startswith(str(path)) and "\n" not in msg
    assert why in msg


def test_binary_file_is_refused_at_call_time(tmp_path: Path) -> None:
    import random

    path = _write(tmp_path / "blob.log", random.Random(7).randbytes(5000))
    with pytest.raises(LogFormatError) as exc:
        read_log(path)
    _assert_refused(exc, path, "not a CAN log (binary data")


def test_prose_is_refused(tmp_path: Path) -> None:
    prose = "\n".join(f"Line {i}: the clutch was slipping again (see note {i})." for i in range(80))
    path = _write(tmp_path / "notes.log", prose + "\n")
    with pytest.raises(LogFormatError) as exc:
        read_log(path)
    _assert_refused(exc, path, f"none of the first {PROBE_LINES} non-comment")


def test_short_prose_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path / "short.log", "just some words\nand more words\n")
    with pytest.raises(LogFormatError) as exc:
        read_log(path)
    _assert_refused(exc, path, "none of the first 2 non-comment")


@pytest.mark.parametrize(
    ("content", "why"),
    [(b"", "empty file"), (b"# only a header\n\n; and nothing\n", "only comment/blank lines")],
)
def test_empty_and_comment_only_files_are_refused(tmp_path: Path, content: bytes, why: str) -> None:
    path = _write(tmp_path / "empty.log", content)
    with pytest.raises(LogFormatError) as exc:
        read_log(path)
    _assert_refused(exc, path, why)


def test_missing_file_and_directory(tmp_path: Path) -> None:
    for path in (tmp_path / "nope.log", tmp_path / "nope.asc", tmp_path / "nope.log.gz"):
        with pytest.raises(LogFormatError) as exc:
            read_log(path)
        _assert_refused(exc, path, "file not found")
    with pytest.raises(LogFormatError) as exc:
        read_log(tmp_path)
    _assert_refused(exc, tmp_path, "directory")


def test_first_frame_after_49_bad_lines_is_a_log_after_50_is_not(tmp_path: Path) -> None:
    good = f"({T0:.6f}) can0 123#00"
    ok = _write(tmp_path / "ok.log", "\n".join(["# hdr", *["junk"] * 49, good]) + "\n")
    frames, stats = _read(ok)
    assert len(frames) == 1 and stats.skipped["corrupted"] == 49

    bad = _write(tmp_path / "bad.log", "\n".join(["# hdr", *["junk"] * 50, good]) + "\n")
    with pytest.raises(LogFormatError) as exc:
        read_log(bad)
    _assert_refused(exc, bad, "none of the first 50")


def test_long_garbage_lines_are_refused_by_the_iterator(tmp_path: Path) -> None:
    # Too long for the 64 KiB look-ahead to decide; the iterator refuses at line 50.
    path = _write(tmp_path / "long.log", ("x" * 3000 + "\n") * 60)
    it = read_log(path)
    with pytest.raises(LogFormatError) as exc:
        list(it)
    _assert_refused(exc, path, "none of the first 50")


def test_no_line_break_in_64k_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path / "one.log", "a" * 100_000)
    with pytest.raises(LogFormatError) as exc:
        read_log(path)
    _assert_refused(exc, path, "no line break")


# --------------------------------------------------------------------------- compressed, utf-16


def test_gzip_candump_and_truncated_gzip(tmp_path: Path) -> None:
    lines = [f"({T0 + i * 0.001:.6f}) can0 123#{i % 256:02X}" for i in range(2000)]
    raw = ("\n".join(lines) + "\n").encode()
    path = tmp_path / "run.log.gz"
    path.write_bytes(gzip.compress(raw))
    frames, stats = _read(path)
    assert len(frames) == 2000 and stats.sources[0]["format"] == "candump.gz"

    cut = tmp_path / "cut.log.gz"
    cut.write_bytes(gzip.compress(raw)[:-200])
    frames, stats = _read(cut)
    assert 0 < len(frames) < 2000
    assert stats.skipped["truncated_last_line"] == 1 and stats.skipped["corrupted"] == 0
    assert "truncated" in stats.warnings[0]

    notgz = _write(tmp_path / "plain.log.gz", raw)
    with pytest.raises(LogFormatError) as exc:
        read_log(notgz)
    _assert_refused(exc, notgz, "not a gzip file")


def test_utf16_log_from_powershell_redirect(tmp_path: Path) -> None:
    text = f"({T0:.6f}) can0 123#0011\r\n({T0:.6f}) can0 124#22\r\n"
    path = _write(tmp_path / "ps.log", text.encode("utf-16"))
    frames, _ = _read(path)
    assert [(f.arbitration_id, f.data) for f in frames] == [(0x123, b"\x00\x11"), (0x124, b"\x22")]


# --------------------------------------------------------------------------- python-can formats


def _messages() -> list[can.Message]:
    msgs = [
        can.Message(
            timestamp=T0 + i * 0.01,
            arbitration_id=0x100 + i % 3,
            data=bytes([i] * 8),
            channel=0,
            is_extended_id=False,
        )
        for i in range(6)
    ]
    msgs += [
        can.Message(timestamp=T0 + 0.1, arbitration_id=0x12345, data=b"\x01", channel=0),
        can.Message(
            timestamp=T0 + 0.11,
            arbitration_id=0x101,
            is_remote_frame=True,
            dlc=2,
            channel=0,
            is_extended_id=False,
        ),
        can.Message(timestamp=T0 + 0.12, is_error_frame=True, channel=0),
        can.Message(
            timestamp=T0 + 0.13,
            arbitration_id=0x102,
            data=bytes(12),
            is_fd=True,
            channel=0,
            is_extended_id=False,
        ),
    ]
    return msgs


@pytest.mark.parametrize("suffix", [".asc", ".blf", ".asc.gz"])
def test_python_can_formats_round_trip(tmp_path: Path, suffix: str) -> None:
    plain = tmp_path / ("run" + suffix.removesuffix(".gz"))
    writer = can.ASCWriter(plain) if plain.suffix == ".asc" else can.BLFWriter(plain)
    with writer:
        for msg in _messages():
            writer.on_message_received(msg)
    path = plain
    if suffix.endswith(".gz"):
        path = tmp_path / ("run" + suffix)
        path.write_bytes(gzip.compress(plain.read_bytes()))

    frames, stats = _read(path, known_ids={0x100, 0x101})
    assert [(f.arbitration_id, f.data[0]) for f in frames] == [
        (0x100, 0),
        (0x101, 1),
        (0x100, 3),
        (0x101, 4),
    ]
    assert all(f.line_no is None and f.channel is not None for f in frames)
    assert not any(f.is_fd or f.is_extended_id for f in frames)
    assert stats.skipped == _counts(unknown_id=2, extended_id=1, remote=1, error_frame=1, can_fd=1)
    assert stats.records_read == len(_messages()) == _accounted(stats)
    # relative (ASC) or absolute (BLF) timestamps, spacing is kept
    assert frames[1].timestamp_s - frames[0].timestamp_s == pytest.approx(0.01, abs=1e-6)
    json.dumps(stats.summary())

    frames, stats = _read(path, accept_extended=True, accept_fd=True)
    assert len(frames) == 8 and stats.skipped == _counts(remote=1, error_frame=1)


def test_python_can_format_refusals(tmp_path: Path) -> None:
    import random

    blf = _write(tmp_path / "bad.blf", random.Random(3).randbytes(3000))
    with pytest.raises(LogFormatError) as exc:
        read_log(blf)
    _assert_refused(exc, blf, "python-can")

    asc = _write(tmp_path / "prose.asc", "Dear diary,\ntoday the clutch judder was bad.\n")
    with pytest.raises(LogFormatError) as exc:
        list(read_log(asc))
    _assert_refused(exc, asc, "not a CAN log (python-can ASCReader found no messages)")

    asc_bin = _write(tmp_path / "bin.asc", random.Random(4).randbytes(3000))
    with pytest.raises(LogFormatError) as exc:
        read_log(asc_bin)
    _assert_refused(exc, asc_bin, "binary data")


def test_mf4_without_asammdf_is_a_clear_error(tmp_path: Path) -> None:
    try:
        import asammdf  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("asammdf installed")
    path = _write(tmp_path / "run.mf4", b"MDF     4.10    ")
    with pytest.raises(LogFormatError) as exc:
        read_log(path)
    _assert_refused(exc, path, "asammdf")


# --------------------------------------------------------------------------- properties

_PROP = settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@_PROP
@given(st.lists(st.binary(max_size=120), max_size=80))
def test_whole_file_garbage_only_ever_raises_log_format_error(
    tmp_path: Path, lines: list[bytes]
) -> None:
    path = _write(tmp_path / "garbage.log", b"\n".join(lines))
    stats = LogReadStats()
    try:
        frames = list(read_log(path, stats=stats))
    except LogFormatError as exc:
        assert str(exc).startswith(str(path)) and "\n" not in str(exc)
        return
    # accidentally a log: then every line is accounted for
    assert _accounted(stats) == stats.records_read
    assert all(isinstance(f, LogFrame) for f in frames)


_ids = st.sampled_from([0x000, 0x0C8, 0x123, 0x7FF])
_valid_frame = st.tuples(
    st.floats(min_value=0, max_value=2e9, allow_nan=False),
    _ids,
    st.binary(max_size=8),
    st.sampled_from(["can0", "vcan0", "can1"]),
)


@_PROP
@given(
    valid=st.lists(_valid_frame, min_size=30, max_size=60),
    garbage=st.lists(
        st.tuples(st.integers(min_value=1, max_value=10_000), st.binary(max_size=30)),
        max_size=8,
    ),
    final_newline=st.booleans(),
)
def test_garbage_lines_mid_file_never_crash(
    tmp_path: Path,
    valid: list[tuple[float, int, bytes, str]],
    garbage: list[tuple[int, bytes]],
    final_newline: bool,
) -> None:
    entries: list[tuple[bytes, tuple[float, int, bytes, str] | None]] = [
        (f"({ts:.6f}) {ch} {cid:03X}#{data.hex().upper()}".encode(), (ts, cid, data, ch))
        for ts, cid, data, ch in valid
    ]
    for pos, junk in garbage:  # never before the first valid line
        entries.insert(1 + pos % len(entries), (junk, None))
    out = bytearray()
    expected: dict[int, tuple[float, int, bytes, str]] = {}
    for raw, frame in entries:
        if frame is not None:
            expected[out.count(b"\n") + 1] = frame
        out += raw + b"\n"
    if not final_newline:
        out = out[:-1]
    assume(out.strip())
    path = _write(tmp_path / "mixed.log", bytes(out))
    n_lines = out.count(b"\n") + (0 if out.endswith(b"\n") else 1)

    stats = LogReadStats()
    frames = list(read_log(path, stats=stats))  # must not raise

    assert stats.records_read == n_lines
    assert _accounted(stats) == n_lines
    got = {f.line_no: f for f in frames}
    if not final_newline:  # a cut last line is skipped, however well it parses
        expected.pop(n_lines, None)
    times = [f.timestamp_s for f in frames]
    assert times == sorted(times)  # time stamps that go back are made monotonic
    stamps = [float(f"{ts:.6f}") for ts, _, _, _ in (expected[k] for k in sorted(expected))]
    for line_no, (ts, cid, data, ch) in expected.items():
        f = got[line_no]
        assert (f.arbitration_id, f.data, f.channel) == (cid, data, ch)
        if stamps == sorted(stamps):
            assert f.timestamp_s == float(f"{ts:.6f}")


_ts_tok = st.one_of(
    st.just("(1.000000)"),
    st.sampled_from(["(1e3)", "(1_0.5)", "()", "(.5)", "(5.)", "(nan)", "(-1.0)", "(１.0)", "1.0"]),
    st.text(alphabet="()0123456789.e+-_", min_size=0, max_size=12),
)
_payload = st.one_of(
    st.binary(max_size=9).map(lambda b: b.hex()),
    st.text(alphabet="0123456789abcdefABCDEFRr#._xG", max_size=20),
    st.sampled_from(["R", "R4", "R9", "#1DEAD", "#G00", "0011223344556677_C", "00_C", "00.11"]),
)


@_PROP
@given(
    ts_tok=_ts_tok,
    id_s=st.sampled_from(["123", "7FF", "000", "12345678", "20000080", "1FFFFFFF"]),
    payload=_payload,
    direction=st.sampled_from(["", " R", " T", " X"]),
)
def test_fast_path_agrees_with_general_parser(
    tmp_path: Path, ts_tok: str, id_s: str, payload: str, direction: str
) -> None:
    """A line on an id seen before (fast path) is judged exactly like one on a new id."""
    line = f"{ts_tok} can0 {id_s}#{payload}{direction}\n"
    known = {0x123, 0x7FF, 0x000, 0x456, 0x1FFFFFFF}
    outcomes = []
    for prime_id in (id_s, "456"):  # same id primes the fast path, another one does not
        prime = f"(0.0) can0 {prime_id}#00\n"
        _, base = _read(_write(tmp_path / "b.log", prime), known_ids=known)
        frames, stats = _read(_write(tmp_path / "p.log", prime + line), known_ids=known)
        delta = {k: stats.skipped[k] - base.skipped[k] for k in SKIP_KINDS}
        outcomes.append(([f for f in frames if f.line_no == 2], stats.corrupted_lines, delta))
    assert outcomes[0] == outcomes[1]
