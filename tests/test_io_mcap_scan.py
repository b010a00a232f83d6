"""The tolerant MCAP scanner: truncation, CRC mismatches, damaged record lengths."""

from __future__ import annotations

import pytest

from builders import chunk_records, make_recording
from semtrack.io.mcap_reader import read_recording
from semtrack.io.mcap_scan import scan_mcap


@pytest.fixture(scope="module")
def small():
    return make_recording()


def test_truncated_recording_keeps_complete_chunks(small):
    data, truth = small
    rec = read_recording(data[: len(data) // 2])
    assert len(rec.frames) >= 0.45 * len(truth)
    scan = rec.report["scan"]
    assert scan["truncated"] and scan["bytes_unreadable"] > 0 and not scan["complete"]
    assert rec.report["frames_lost"] == len(truth) - len(rec.frames)
    assert rec.plan is not None  # the attachment comes first
    for f, t in zip(rec.frames, truth):
        assert f.stamp_ns == t[0]


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_crc_mismatch_skips_only_that_chunk(compression):
    data, truth = make_recording(compression=compression)
    scan = scan_mcap(data)
    assert scan.report["chunks_damaged"] == 0
    # flip one byte near the end of the 5th chunk's data
    at, length = chunk_records(data)[4]
    bad = bytearray(data)
    bad[at + 9 + length - 20] ^= 0x5A
    rec = read_recording(bytes(bad))
    sc = rec.report["scan"]
    assert sc["chunks_damaged"] == 1 and len(sc["damaged"]) == 1
    if compression == "none":
        assert "CRC mismatch" in sc["damaged"][0]["reason"]
    assert len(rec.frames) == len(truth) - 4
    assert rec.report["odometry_bridged"] == 1
    # without CRC checks the flipped byte in an uncompressed chunk may pass unnoticed
    assert len(read_recording(bytes(bad), validate_crcs=False).frames) >= len(truth) - 5


def test_damaged_record_length_resynchronises(small):
    data, truth = small
    scan = scan_mcap(data)
    # corrupt the length field of the 3rd chunk: the reader must find the 4th one
    pos, chunks = 8, []
    while True:
        op, length = data[pos], int.from_bytes(data[pos + 1 : pos + 9], "little")
        if op == 0x06:
            chunks.append(pos)
        if op == 0x02 or len(chunks) > 3:
            break
        pos += 9 + length
    bad = bytearray(data)
    bad[chunks[2] + 8] = 0x7F  # length becomes enormous
    rec = read_recording(bytes(bad))
    assert scan.report["chunks_damaged"] == 0
    assert rec.report["scan"]["chunks_damaged"] >= 1
    assert len(rec.frames) == len(truth) - 4
