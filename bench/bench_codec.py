"""Codec speed: the generated encoders and fast decode path against the generic
walk and the full validators, in the same process (microseconds per message).

The generic forms are what `testbed.codec` falls back to, so the ratio is the
gain of the generated code on every publisher's and receiver's path.
"""

from __future__ import annotations

import timeit

import msgpack

from testbed.codec import _DECODERS, _to_wire, decode, encode, schema_name
from testbed.messages import MESSAGE_TYPES, BodyState, ControllerStatus, ForceReading, TruthState

N = 20000


def generic_encode(msg: object) -> bytes:
    name = schema_name(msg)
    return msgpack.packb([name, MESSAGE_TYPES[name][1], _to_wire(msg)], use_bin_type=True)


def generic_decode(data: bytes) -> object:
    name, _version, body = msgpack.unpackb(data, raw=False, strict_map_key=True)
    return _DECODERS[name][1](body, name)


def us(fn: object, arg: object) -> float:
    return min(timeit.repeat(lambda: fn(arg), number=N, repeat=3)) / N * 1e6  # type: ignore[operator]


def main() -> None:
    z6 = (0.0,) * 6
    samples = {
        "ForceReading": ForceReading(123456789, 5, 1, 1.0),
        "TruthState (3 bodies)": TruthState(1, 2, tuple(BodyState(f"b{i}", 1.0, 2.0, 0.1, 0.0, 0.0, 0.0)
                                                        for i in range(3))),
        "ControllerStatus": ControllerStatus(1, 2, 0.1, 0.2, 0.3, 4.0, False, z6, z6, z6, z6, z6, z6,
                                             z6, (0.0, 0.0, 0.0), False, "", (0.1, 0.2)),
    }
    for name, msg in samples.items():
        data = encode(msg)
        assert data == generic_encode(msg) and decode(data) == generic_decode(data) == msg
        e, ge = us(encode, msg), us(generic_encode, msg)
        d, gd = us(decode, data), us(generic_decode, data)
        print(f"{name:22s} encode {e:5.2f} us (generic {ge:5.2f}, ratio {e / ge:.2f})   "
              f"decode {d:5.2f} us (full validators {gd:5.2f}, ratio {d / gd:.2f})")


if __name__ == "__main__":
    main()
