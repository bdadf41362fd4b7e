"""An attacker on the vehicle's UDP link, as its own process with pymavlink: forges or replays commands.

    python tests/security/attacker.py --port P --mode unsigned|wrongkey|poison|replay [--capture FILE]

It claims the ground station's identity (system 255, component 190) and sends, three times each, ARM
(COMMAND_LONG 400), MISSION_COUNT(3) and PARAM_SET RTL_ALT=9999 to vehicle 1:
  unsigned  no signature at all;   wrongkey  signed with a random key;
  poison    signed with a random key and a timestamp near 2**48, to block the GCS's stream if the
            vehicle stored timestamps before checking signatures (stock pymavlink does);
  replay    re-sends the captured datagrams in FILE (hex, one per line) byte for byte.
Then it listens for 1 s and prints one JSON line: what the vehicle answered it.
"""
from __future__ import annotations

import argparse
import json
import os
import secrets
import socket
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink


def forged(mode: str) -> list[bytes]:
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    if mode in ("wrongkey", "poison"):
        mav.signing.secret_key = secrets.token_bytes(32)
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = 2**48 - 100 if mode == "poison" else int((time.time() - 1420070400) * 1e5)
    msgs = [M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0),
            M.MAVLink_mission_count_message(1, 1, 3, 0),
            M.MAVLink_param_set_message(1, 1, b"RTL_ALT", 9999.0, M.MAV_PARAM_TYPE_INT32)]
    return [m.pack(mav) for m in msgs for _ in range(3)]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--mode", choices=("unsigned", "wrongkey", "poison", "replay"), required=True)
    ap.add_argument("--capture")
    a = ap.parse_args()
    if a.mode == "replay":
        with open(a.capture) as f:
            frames = [bytes.fromhex(line) for line in f if line.strip()]
    else:
        frames = forged(a.mode)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.1)
    for fr in frames:
        s.sendto(fr, ("127.0.0.1", a.port))
        time.sleep(0.01)
    parser = M.MAVLink(None)                  # no key: the attacker reads the (signed, not secret) traffic
    parser.robust_parsing = True
    seen: dict[str, int] = {}
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        try:
            data = s.recv(65536)
        except socket.timeout:
            continue
        for m in parser.parse_buffer(data) or []:
            t = m.get_type()
            if t == "COMMAND_ACK" or t.startswith("MISSION_REQUEST") or t == "MISSION_ACK" or \
                    (t == "PARAM_VALUE" and m.param_id == "RTL_ALT") or t == "STATUSTEXT":
                key = f"{t}:{m.text}" if t == "STATUSTEXT" else t
                seen[key] = seen.get(key, 0) + 1
    print(json.dumps({"mode": a.mode, "sent": len(frames), "answers": seen}))


if __name__ == "__main__":
    main()
