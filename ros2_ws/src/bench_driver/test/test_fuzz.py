"""Fuzz the streaming decoder: random and mutated input never raises; valid frames survive.

Every mutation below makes a frame invalid (CRC-16/CCITT catches all 1-3 bit errors here).
"""

from __future__ import annotations

import random

from bench_driver import protocol as proto

NAMES = list(proto.MESSAGES)


def random_frame(rng: random.Random, seq: int) -> bytes:
    name = rng.choice(NAMES)
    spec = proto.MESSAGES[name]
    payload = bytes(rng.randrange(256) for _ in range(spec.size))
    return proto.frame_bytes(spec.id, seq, payload)


def mutate(frame: bytes, rng: random.Random) -> bytes:
    b = bytearray(frame)
    kind = rng.randrange(4)
    if kind == 0 and b:  # flip bits
        for _ in range(rng.randint(1, 3)):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
    elif kind == 1:  # truncate
        b = b[: rng.randrange(len(b))]
    elif kind == 2:  # insert bytes strictly inside the frame
        pos = rng.randrange(1, len(b))
        b[pos:pos] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 4)))
    else:  # delete bytes
        pos = rng.randrange(len(b))
        del b[pos : pos + rng.randint(1, 3)]
    return bytes(b)


def test_fuzz_random_and_mutated_frames_never_raise() -> None:
    rng = random.Random(12345)
    dec = proto.StreamDecoder()
    n = 0
    for i in range(12000):
        kind = i % 3
        if kind == 0:
            data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 120)))
        elif kind == 1:
            data = mutate(random_frame(rng, i & 0xFF), rng)
        else:  # SOF-heavy garbage: worst case for resynchronisation
            data = bytes(rng.choice((0xA5, 0x5A, rng.randrange(256))) for _ in range(40))
        for fr in dec.feed(data, now=i * 1e-3) + dec.poll(i * 1e-3):
            proto.decode_frame(fr)  # must not raise either
        n += 1
    dec.flush()
    assert n >= 10000
    s = dec.stats
    assert s.bad_crc + s.truncated + s.bad_length > 1000
    assert len(dec._buf) == 0


def test_valid_frames_interleaved_with_garbage_are_all_recovered() -> None:
    rng = random.Random(777)
    sent: list[tuple[int, int, bytes]] = []
    stream = bytearray()
    for i in range(10000):
        fr = random_frame(rng, i & 0xFF)
        sent.append((fr[3], fr[4], fr[proto.HEADER_SIZE : -2]))
        stream += fr
        r = rng.random()
        if r < 0.3:
            stream += bytes(rng.randrange(256) for _ in range(rng.randrange(1, 30)))
        elif r < 0.4:  # a mutated (invalid) frame between valid ones
            stream += mutate(random_frame(rng, 0), rng)
        elif r < 0.5:
            stream += proto.SOF  # a bare start-of-frame
    dec = proto.StreamDecoder()
    got = []
    pos = 0
    while pos < len(stream):
        step = rng.randint(1, 300)
        got += dec.feed(stream[pos : pos + step])
        pos += step
    got += dec.flush()
    received = [(f.msg_id, f.seq, f.payload) for f in got]
    # Every valid frame comes out, in order; a garbage run may (very rarely) form an extra
    # valid frame by chance, so check `sent` is a subsequence of `received`.
    it = iter(received)
    missing = [s for s in sent if not any(r == s for r in it)]
    assert missing == []
    assert len(received) - len(sent) <= 2
