"""adapters/upload.py: the chunked BVH upload's codec and reassembly, bytes in, events out."""
from __future__ import annotations

import pytest

from umsd_live.adapters.upload import (MAX_CHUNK, Assembler, UploadBudget, UploadDone, UploadError, UploadFailed,
                                       chunks, decode_chunk, encode_chunk, safe_name)

DATA = bytes(range(256)) * 500  # 128,000 bytes: 3 chunks of at most 48 KiB


def feed_all(asm: Assembler, frames: list[bytes], t: float = 0.0) -> list:
    return [asm.feed(f, t) for f in frames]


def test_in_order_chunks_give_the_file_back_and_release_the_budget():
    budget = UploadBudget(1 << 20)
    asm = Assembler(budget)
    frames = chunks("u1", "my walk.bvh", DATA, avatar="me")
    assert len(frames) == 3 and all(len(f) <= MAX_CHUNK + 200 for f in frames)
    out = feed_all(asm, frames[:-1])
    assert out == [None, None] and budget.held == len(DATA)  # reserved at seq 0 for the declared size
    done = asm.feed(frames[-1], 0.1)
    assert done == UploadDone("u1", "my_walk.bvh", DATA, "me")
    assert budget.held == 0 and asm.active is None
    # the next upload on the same connection works; an empty file is one chunk
    assert asm.feed(chunks("u2", "e.bvh", b"")[0], 0.2) == UploadDone("u2", "e.bvh", b"", "")


def test_out_of_order_is_one_error_then_silence_and_a_new_upload_works():
    budget = UploadBudget()
    asm = Assembler(budget)
    f = chunks("u1", "a.bvh", DATA)
    assert asm.feed(f[0], 0) is None
    bad = asm.feed(f[2], 0)
    assert isinstance(bad, UploadFailed) and bad.kind == "order" and "chunk 2 out of order (expected 1)" in bad.reason
    assert budget.held == 0 and asm.active is None
    assert asm.feed(f[1], 0) is None  # later chunks of the failed upload: ignored, not answered again
    stray = asm.feed(chunks("zz", "a.bvh", DATA)[1], 0)  # a chunk of an upload never begun
    assert stray.kind == "order" and "expected 0" in stray.reason
    assert feed_all(asm, chunks("u2", "a.bvh", DATA))[-1].data == DATA
    # a repeated chunk is out of order too
    g = chunks("u3", "a.bvh", DATA)
    assert asm.feed(g[0], 0) is None and asm.feed(g[1], 0) is None
    assert asm.feed(g[1], 0).kind == "order"
    assert feed_all(asm, g)[-1].data == DATA  # after the error, seq 0 under the same id starts it over


def test_one_upload_at_a_time_per_connection():
    asm = Assembler(UploadBudget())
    a, b = chunks("a", "a.bvh", DATA), chunks("b", "b.bvh", DATA)
    assert asm.feed(a[0], 0) is None
    busy = asm.feed(b[0], 0)
    assert busy.kind == "busy" and "upload a is still in progress" in busy.reason
    assert asm.feed(b[1], 0) is None  # the refused one's later chunks: silence
    assert feed_all(asm, a[1:])[-1] == UploadDone("a", "a.bvh", DATA, "")


def test_oversize_is_refused_before_the_data_and_sizes_must_add_up():
    budget = UploadBudget()
    asm = Assembler(budget, max_bytes=100_000)
    big = asm.feed(chunks("u", "big.bvh", DATA)[0], 0)
    assert big.kind == "size" and "big.bvh is 128000 bytes, at most 100000 (0 MiB)" in big.reason and budget.held == 0
    asm = Assembler(budget)
    over = asm.feed(encode_chunk({"upload": "v", "seq": 0, "last": False, "name": "a.bvh", "size": 10}, b"x" * 11), 0)
    assert over.kind == "size" and "more than the declared 10 bytes" in over.reason and budget.held == 0
    short = asm.feed(encode_chunk({"upload": "w", "seq": 0, "last": True, "name": "a.bvh", "size": 10}, b"x" * 9), 0)
    assert short.kind == "size" and "9 bytes, 10 declared" in short.reason
    fat = asm.feed(encode_chunk({"upload": "f", "seq": 0, "last": False, "name": "a.bvh", "size": 1 << 20},
                                b"x" * (MAX_CHUNK + 1)), 0)
    assert fat.kind == "size" and f"at most {MAX_CHUNK}" in fat.reason and budget.held == 0


def test_the_global_budget_is_shared_by_connections():
    budget = UploadBudget(200_000)
    one, two = Assembler(budget), Assembler(budget)
    assert one.feed(chunks("a", "a.bvh", DATA)[0], 0) is None
    refused = two.feed(chunks("b", "b.bvh", DATA)[0], 0)
    assert refused.kind == "busy" and "holds 0 MiB of uploads" in refused.reason and budget.held == len(DATA)
    one.close()  # a connection that goes away gives its reservation back
    assert budget.held == 0
    assert two.feed(chunks("c", "b.bvh", DATA)[0], 0) is None and budget.held == len(DATA)


@pytest.mark.parametrize("name, want", [
    ("walk.bvh", "walk.bvh"), ("C:\\mocap\\My Walk (2).BVH", "My_Walk__2_.BVH"), ("../../etc/x.bvh", "x.bvh"),
    ("..hidden.bvh", "hidden.bvh"), ("schöner.bvh", "sch_ner.bvh")])
def test_names_are_sanitised(name, want):
    assert safe_name(name) == want


@pytest.mark.parametrize("name, why", [
    ("", "needs a file name"), (None, "needs a file name"), ("../../etc/passwd", "not a .bvh file name"),
    ("clip.txt", "not a .bvh file name"), (".bvh", "not a .bvh file name"), ("a/", "not a .bvh file name"),
    ("a\nb.bvh", "control characters"), ("x" * 200 + ".bvh", "too long")])
def test_bad_names_are_refused(name, why):
    with pytest.raises(UploadError) as e:
        safe_name(name)
    assert e.value.kind == "name" and why in str(e.value)
    asm = Assembler(UploadBudget())
    r = asm.feed(encode_chunk({"upload": "u", "seq": 0, "last": True, "name": name, "size": 1}, b"x"), 0)
    assert r.kind == "name" and why in r.reason and asm.active is None and asm.budget.held == 0


def test_bad_avatar_name_and_bad_headers():
    asm = Assembler(UploadBudget())
    r = asm.feed(chunks("u", "a.bvh", b"x", avatar="../x")[0], 0)
    assert r.kind == "name" and "avatar names are" in r.reason
    for frame, why in ((b"", "no header"), (b"\x00", "no header"), (b"\x00\x00{}", "header of 0 bytes"),
                       (b"\x00\x10{}", "within the message"), (b"\x00\x02[]", "must be a JSON object"),
                       (b"\x00\x03{x}", "not JSON"), (b"\x00\x02\xff\xfe", "not JSON"),
                       (encode_chunk({"upload": "a b", "seq": 0}), "upload id must be"),
                       (encode_chunk({"upload": "a", "seq": -1}), "seq must be"),
                       (encode_chunk({"upload": "a", "seq": True}), "seq must be"),
                       (encode_chunk({"upload": "a", "seq": 0, "last": 1}), "'last' must be"),
                       (encode_chunk({"upload": "a", "seq": 0, "last": True, "name": "a.bvh", "size": "3"}, b"abc"),
                        "'size'")):
        r = asm.feed(frame, 0)
        assert isinstance(r, UploadFailed) and r.kind == "header" and why in r.reason, (frame, r)
    assert asm.budget.held == 0
    h, d = decode_chunk(encode_chunk({"upload": "a", "seq": 3}, b"xyz"))
    assert h == {"upload": "a", "seq": 3} and d == b"xyz"


def test_a_stalled_upload_times_out_and_gives_its_bytes_back():
    budget = UploadBudget()
    asm = Assembler(budget, stall_s=10.0)
    f = chunks("u", "a.bvh", DATA)
    assert asm.feed(f[0], 100.0) is None and asm.feed(f[1], 105.0) is None
    assert asm.expire(114.9) is None  # 9.9 s since the last chunk
    r = asm.expire(115.1)
    assert r.kind == "stalled" and "no chunk for 10 s" in r.reason and f"{2 * MAX_CHUNK} of {len(DATA)} bytes" in r.reason
    assert budget.held == 0 and asm.active is None and asm.expire(200.0) is None
    assert asm.feed(f[2], 116.0) is None  # the dropped upload's last chunk: ignored
