"""Reads the commands a Meshcat ``StaticHtml()`` page replays: each is a msgpack message in a
``data:`` URI (``fetch("data:application/octet-binary;base64,...")``). A small msgpack reader
(the types Meshcat sends) so that the tests need no extra package."""
from __future__ import annotations

import base64
import re
import struct


class _Reader:
    def __init__(self, data: bytes):
        self.d, self.i = data, 0

    def take(self, n: int) -> bytes:
        out = self.d[self.i:self.i + n]
        if len(out) != n:
            raise ValueError("msgpack: truncated")
        self.i += n
        return out

    def uint(self, n: int) -> int:
        return int.from_bytes(self.take(n), "big")

    def read(self):
        b = self.take(1)[0]
        if b <= 0x7F:
            return b
        if 0x80 <= b <= 0x8F:
            return self.map(b & 0x0F)
        if 0x90 <= b <= 0x9F:
            return [self.read() for _ in range(b & 0x0F)]
        if 0xA0 <= b <= 0xBF:
            return self.take(b & 0x1F).decode("utf-8", "replace")
        if b >= 0xE0:
            return b - 0x100
        simple = {0xC0: None, 0xC2: False, 0xC3: True}
        if b in simple:
            return simple[b]
        if b in (0xC4, 0xC5, 0xC6):                      # bin 8/16/32
            return self.take(self.uint(1 << (b - 0xC4)))
        if b in (0xC7, 0xC8, 0xC9):                      # ext 8/16/32
            n = self.uint(1 << (b - 0xC7))
            return ("ext", self.take(1)[0], self.take(n))
        if b == 0xCA:
            return struct.unpack(">f", self.take(4))[0]
        if b == 0xCB:
            return struct.unpack(">d", self.take(8))[0]
        if 0xCC <= b <= 0xCF:                            # uint 8-64
            return self.uint(1 << (b - 0xCC))
        if 0xD0 <= b <= 0xD3:                            # int 8-64
            n = 1 << (b - 0xD0)
            return int.from_bytes(self.take(n), "big", signed=True)
        if 0xD4 <= b <= 0xD8:                            # fixext 1-16
            n = 1 << (b - 0xD4)
            return ("ext", self.take(1)[0], self.take(n))
        if b in (0xD9, 0xDA, 0xDB):                      # str 8/16/32
            return self.take(self.uint(1 << (b - 0xD9))).decode("utf-8", "replace")
        if b in (0xDC, 0xDD):                            # array 16/32
            return [self.read() for _ in range(self.uint(2 if b == 0xDC else 4))]
        if b in (0xDE, 0xDF):                            # map 16/32
            return self.map(self.uint(2 if b == 0xDE else 4))
        raise ValueError(f"msgpack: unknown type byte {b:#x}")

    def map(self, n: int) -> dict:
        out = {}
        for _ in range(n):
            k = self.read()
            out[k] = self.read()
        return out


def unpack(data: bytes):
    return _Reader(data).read()


def commands(html: str) -> list:
    """Every command of the page, in order, as decoded dicts."""
    return [unpack(base64.b64decode(b)) for b in re.findall(r'data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)',
                                                             html)]


def animation_tracks(html: str) -> dict:
    """{(path, property): [(frame, value), ...]} of the page's recorded animation."""
    out = {}
    for c in commands(html):
        if c.get("type") != "set_animation":
            continue
        for a in c["animations"]:
            for track in a["clip"]["tracks"]:
                out[(a["path"], track["name"].lstrip("."))] = [(k["time"], k["value"]) for k in track["keys"]]
    return out


def visible_at(track, frame: int, default=True):
    """The value of a visibility track at ``frame`` (three.js holds each key until the next; before
    the first key, the first key's value)."""
    if not track:
        return default
    value = track[0][1]
    for f, v in track:
        if f <= frame:
            value = v
    return value
