#!/usr/bin/env python3
"""Independent PACMod codec reference for tests/cantools_codec.rs.

Loads a DBC with `cantools` (strict) and answers one JSON request per stdin
line with one JSON response per stdout line:

  {"op": "decode", "name": "STEERING_CMD", "id": 300, "data": "01fc18..."}
    -> {"ok": true, "id": 300, "dlc": 8, "signals": {"ENABLE": 1, ...}}
  {"op": "meta", "name": "STEERING_CMD"}
    -> {"ok": true, "id": 300, "dlc": 8, "signals": {"POSITION": {"scale": 0.001, ...}}}
  {"op": "encode", "name": "STEERING_CMD", "signals": {...}}
    -> {"ok": true, "id": 300, "data": "01fc18..."}

Errors are reported per line as {"ok": false, "error": "..."} so that the
Rust side can fail with context. Usage: cantools_check.py DBC_PATH
"""
import json
import sys

import cantools


def main() -> int:
    if len(sys.argv) != 2:
        print("usage: cantools_check.py DBC_PATH", file=sys.stderr)
        return 2
    db = cantools.database.load_file(sys.argv[1], strict=True)
    for line in sys.stdin:
        line = line.strip()
        if not line:
            continue
        try:
            req = json.loads(line)
            msg = db.get_message_by_name(req["name"])
            if req["op"] == "decode":
                data = bytes.fromhex(req["data"])
                if req["id"] != msg.frame_id:
                    raise ValueError(f"id {req['id']:#x} != DBC {msg.frame_id:#x}")
                sigs = msg.decode(data, decode_choices=False, scaling=True)
                out = {"ok": True, "id": msg.frame_id, "dlc": msg.length,
                       "signals": {k: float(v) for k, v in sigs.items()}}
            elif req["op"] == "meta":
                out = {"ok": True, "id": msg.frame_id, "dlc": msg.length,
                       "signals": {s.name: {"scale": float(s.scale), "offset": float(s.offset),
                                            "min": s.minimum, "max": s.maximum,
                                            "length": s.length, "signed": s.is_signed,
                                            "byte_order": s.byte_order}
                                   for s in msg.signals}}
            elif req["op"] == "encode":
                # strict=False: SHIFT_CMD NONE (7) is outside the DBC's [0|4].
                data = msg.encode(req["signals"], scaling=True, strict=False)
                out = {"ok": True, "id": msg.frame_id, "data": data.hex()}
            else:
                raise ValueError(f"unknown op {req['op']!r}")
        except Exception as exc:  # report, keep answering
            out = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
        print(json.dumps(out), flush=False)
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
