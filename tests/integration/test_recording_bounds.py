"""Recordings are bounded by what reading them may cost, not by what their records claim.

The files here are built record by record (MCAP spec: opcode, u64 length, body) so they can lie:
a 35 kB chunk that inflates to 1 GiB (zstd and lz4), a 7.7 kB chunk of 2 million messages, and a
chunk that declares a small size but inflates to more.
"""

from __future__ import annotations

import contextlib
import struct
import subprocess
import sys
import tracemalloc
import zlib

import lz4.frame
import pytest
import zstandard

from hoexp.recording import read_run
from hoexp.recording.scan import RecordingTooLarge, ScanLimits, scan_file

MAGIC = b"\x89MCAP0\r\n"


def _string(s: str) -> bytes:
    return struct.pack("<I", len(s)) + s.encode()


def _record(opcode: int, body: bytes) -> bytes:
    return struct.pack("<BQ", opcode, len(body)) + body


def _chunk(compression: str, compressed: bytes, size: int, crc: int = 0) -> bytes:
    body = struct.pack("<QQQI", 0, 0, size, crc) + _string(compression) + struct.pack("<Q", len(compressed))
    return _record(0x06, body + compressed)


def _file(*records: bytes) -> bytes:
    return MAGIC + _record(0x01, _string("") + _string("test")) + b"".join(records)


def _zstd_zeros(size: int) -> bytes:
    out = zstandard.ZstdCompressor(level=3).compressobj(size=size)
    piece = bytes(2**20)
    return b"".join(out.compress(piece) for _ in range(size // len(piece))) + out.flush()


def _lz4_zeros(size: int) -> bytes:
    comp = lz4.frame.LZ4FrameCompressor(compression_level=9)
    piece = bytes(2**20)
    return comp.begin() + b"".join(comp.compress(piece) for _ in range(size // len(piece))) + comp.flush()


GIB = 2**30


@contextlib.contextmanager
def count_decompressors():
    """Count every zstd and lz4 decompressor made or one-shot decompression called while inside:
    {name: calls}. The real ones still run (a decompression-bomb check needs them not to)."""
    calls: dict[str, int] = {}
    targets = [
        (zstandard, "ZstdDecompressor"),
        (zstandard, "decompress"),
        (lz4.frame, "LZ4FrameDecompressor"),
        (lz4.frame, "decompress"),
        (lz4.frame, "decompress_chunk"),
        (lz4.frame, "open"),
    ]
    saved = [(mod, name, getattr(mod, name)) for mod, name in targets if hasattr(mod, name)]

    def counted(name, real):
        def wrapper(*args, **kwargs):
            calls[name] = calls.get(name, 0) + 1
            return real(*args, **kwargs)

        return wrapper

    for mod, name, real in saved:
        setattr(mod, name, counted(f"{mod.__name__}.{name}", real))
    try:
        yield calls
    finally:
        for mod, name, real in saved:
            setattr(mod, name, real)


@pytest.mark.parametrize("compression,pack", [("zstd", _zstd_zeros), ("lz4", _lz4_zeros)])
def test_a_gigabyte_chunk_in_a_small_file_is_refused_before_inflating(tmp_path, compression, pack):
    path = tmp_path / f"bomb-{compression}.mcap"
    path.write_bytes(_file(_chunk(compression, pack(GIB), GIB)))
    assert path.stat().st_size < 5 * 2**20
    tracemalloc.start()
    try:
        with (
            count_decompressors() as calls,
            pytest.raises(RecordingTooLarge, match=r"declares 1024\.0 MiB uncompressed.*decompression bomb"),
        ):
            read_run(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # refused before inflating: no decompressor made or called, and never more than the file's size in memory
    assert calls == {}, calls
    assert peak < 2 * path.stat().st_size + 2**20, (
        f"{peak / 2**20:.1f} MiB allocated reading a {path.stat().st_size} B file"
    )
    proc = subprocess.run(
        [sys.executable, "-m", "hoexp", "analyze", str(path), "--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert f"{path}: " in proc.stderr and "decompression bomb" in proc.stderr, proc.stderr


def test_two_million_messages_in_a_tiny_file_exceed_the_files_budget(tmp_path):
    message = _record(0x05, struct.pack("<HIQQ", 1, 0, 0, 0))  # 31 bytes, no payload
    n = 2_000_000
    payload = message * n
    path = tmp_path / "many.mcap"
    path.write_bytes(_file(_chunk("zstd", zstandard.ZstdCompressor(level=19).compress(payload), len(payload))))
    assert path.stat().st_size < 20_000
    with pytest.raises(RecordingTooLarge, match="allowed for this"):
        scan_file(path)
    # The same records are read when the caller allows that much (the limit is what decides).
    scan = scan_file(path, ScanLimits(min_budget_bytes=len(payload)))
    assert len(scan.messages) == n


def test_a_chunk_that_inflates_beyond_its_declared_size_is_where_the_file_breaks(tmp_path):
    data = bytes(10 * 2**20)
    path = tmp_path / "liar.mcap"
    path.write_bytes(_file(_chunk("zstd", zstandard.ZstdCompressor().compress(data), 1000, zlib.crc32(data[:1000]))))
    with count_decompressors() as calls:
        scan = scan_file(path)
    assert scan.messages == [] and "does not match its declared size" in scan.problem
    assert calls == {"zstandard.ZstdDecompressor": 1}  # what the bomb test counts is what the scanner uses
