"""Decoders of the MRFA wire format, written from docs/wire.md alone (WIRE_VERSION 7).

postcard (Zenoh, recordings): the fields in order, u8 as one raw byte, wider integers as
varints (signed ones zigzag), f64 as 8 little-endian bytes, fixed-size arrays without a length
prefix, padding left out, variable arrays as a varint length then their elements.

iceoryx2 (shared memory): the #[repr(C)] structs, as ctypes structures whose type_name() is
the stable name iceoryx2 checks (mrfa::SensorFrame, ...).
"""

import ctypes
import struct

WIRE_VERSION = 7
MAX_MODULES = 64


def fnv1a32(text: str) -> int:
    """The Header's array_hash: FNV-1a (32 bit) of the array instance name."""
    h = 0x811C9DC5
    for b in text.encode():
        h = ((h ^ b) * 0x01000193) & 0xFFFFFFFF
    return h


class Reader:
    """A postcard reader over one frame's bytes."""

    def __init__(self, data: bytes):
        self.data = data
        self.pos = 0

    def u8(self) -> int:
        v = self.data[self.pos]
        self.pos += 1
        return v

    def varint(self) -> int:
        shift, value = 0, 0
        while True:
            b = self.u8()
            value |= (b & 0x7F) << shift
            if b < 0x80:
                return value
            shift += 7
            if shift > 70:
                raise ValueError("varint longer than 10 bytes")

    def f64(self) -> float:
        (v,) = struct.unpack_from("<d", self.data, self.pos)
        self.pos += 8
        return v

    def f64s(self, n: int) -> list:
        return [self.f64() for _ in range(n)]

    def end(self) -> None:
        if self.pos != len(self.data):
            raise ValueError(f"{len(self.data) - self.pos} bytes left over")


def header(r: Reader) -> dict:
    h = {"wire_version": r.varint(), "sender": r.varint(), "array_hash": r.varint(), "seq": r.varint()}
    if h["wire_version"] != WIRE_VERSION:
        raise ValueError(f"wire_version {h['wire_version']}, this decoder reads {WIRE_VERSION}")
    return h


def sensor_frame(data: bytes) -> dict:
    """A postcard SensorFrame (channel mrfa/{array}/sensors)."""
    r = Reader(data)
    f = {"header": header(r), "tick": r.varint(), "t_s": r.f64(), "flags": r.varint(), "modules": []}
    for _ in range(r.varint()):
        f["modules"].append(
            {
                "id": r.varint(),
                "esc_failsafe": r.u8(),
                "z_m": r.f64(),
                "vz_m_s": r.f64(),
                "euler_rad": r.f64s(3),
                "body_rate_rad_s": r.f64s(3),
                "esc_output": r.f64(),
                "esc_input": r.f64(),
            }
        )
    r.end()
    return f


def event(data: bytes) -> dict:
    """A postcard Event (channel mrfa/{array}/events)."""
    r = Reader(data)
    e = {"header": header(r), "t_s": r.f64(), "kind": r.varint(), "id": r.varint(), "leader": r.varint()}
    e["epoch"], e["value"] = r.varint(), r.f64()
    n = r.varint()
    e["text"] = r.data[r.pos : r.pos + n].decode()
    r.pos += n
    r.end()
    return e


class Header(ctypes.Structure):
    _fields_ = [("wire_version", ctypes.c_uint16), ("sender", ctypes.c_uint16), ("array_hash", ctypes.c_uint32), ("seq", ctypes.c_uint64)]


class ModuleReading(ctypes.Structure):
    _fields_ = [
        ("id", ctypes.c_uint16),
        ("esc_failsafe", ctypes.c_uint8),
        ("_pad", ctypes.c_uint8 * 5),
        ("z_m", ctypes.c_double),
        ("vz_m_s", ctypes.c_double),
        ("euler_rad", ctypes.c_double * 3),
        ("body_rate_rad_s", ctypes.c_double * 3),
        ("esc_output", ctypes.c_double),
        ("esc_input", ctypes.c_double),
    ]


class SensorFrame(ctypes.Structure):
    """The iceoryx2 payload of mrfa/{array}/sensors (5672 bytes)."""

    _fields_ = [
        ("header", Header),
        ("tick", ctypes.c_uint64),
        ("t_s", ctypes.c_double),
        ("count", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("modules", ModuleReading * MAX_MODULES),
    ]

    @staticmethod
    def type_name() -> str:
        return "mrfa::SensorFrame"

    def as_dict(self) -> dict:
        h = self.header
        mods = []
        for m in self.modules[: self.count]:
            mods.append(
                {
                    "id": m.id,
                    "esc_failsafe": m.esc_failsafe,
                    "z_m": m.z_m,
                    "vz_m_s": m.vz_m_s,
                    "euler_rad": list(m.euler_rad),
                    "body_rate_rad_s": list(m.body_rate_rad_s),
                    "esc_output": m.esc_output,
                    "esc_input": m.esc_input,
                }
            )
        hd = {"wire_version": h.wire_version, "sender": h.sender, "array_hash": h.array_hash, "seq": h.seq}
        return {"header": hd, "tick": self.tick, "t_s": self.t_s, "flags": self.flags, "modules": mods}


assert ctypes.sizeof(ModuleReading) == 88 and ctypes.sizeof(SensorFrame) == 5672, "layout of docs/wire.md"
