"""Print an MRFA array's sensor frames and events over Zenoh, with Zenoh's default settings.

    mrfa up mrfa-1 --transport zenoh          # ground endpoint tcp/127.0.0.1:7446
    python zenoh_sensors.py mrfa-1 [--endpoint tcp/127.0.0.1:7446] [--duration 60] [--summary]

Connects as a client to the array's ground endpoint (docs/wire.md, "Ground stations"): one
loopback endpoint, scouting off, nothing else set. Prints one JSON line per frame, or with
--summary one line per second (frames so far, the longest gap) and a final JSON summary.
"""

import argparse
import json
import sys
import threading
import time

import zenoh

import mrfa_wire


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("array", help="array instance name (mrfa status lists them)")
    ap.add_argument("--endpoint", default="tcp/127.0.0.1:7446", help="the array's ground endpoint")
    ap.add_argument("--duration", type=float, default=10.0, help="seconds to listen")
    ap.add_argument("--summary", action="store_true", help="counts once a second instead of every frame")
    a = ap.parse_args()

    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([a.endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")

    want_hash = mrfa_wire.fnv1a32(a.array)
    lock = threading.Lock()
    stats = {"sensors": 0, "events": 0, "presence": 0, "command": 0, "decode_errors": 0, "foreign": 0, "first_tick": None, "last_tick": None}
    last_at = [None]
    max_gap = [0.0]

    def note(kind: str) -> None:
        now = time.monotonic()
        if last_at[0] is not None:
            max_gap[0] = max(max_gap[0], now - last_at[0])
        last_at[0] = now
        stats[kind] += 1

    def on_sensors(sample) -> None:
        try:
            f = mrfa_wire.sensor_frame(sample.payload.to_bytes())
        except (ValueError, IndexError) as e:
            with lock:
                stats["decode_errors"] += 1
            print(f"undecodable sensor frame: {e}", file=sys.stderr)
            return
        with lock:
            if f["header"]["array_hash"] != want_hash:
                stats["foreign"] += 1
                return
            note("sensors")
            stats["first_tick"] = f["tick"] if stats["first_tick"] is None else stats["first_tick"]
            stats["last_tick"] = f["tick"]
        if not a.summary:
            print(json.dumps({"channel": "sensors", **f}), flush=True)

    def on_events(sample) -> None:
        try:
            e = mrfa_wire.event(sample.payload.to_bytes())
        except (ValueError, IndexError, UnicodeDecodeError) as err:
            with lock:
                stats["decode_errors"] += 1
            print(f"undecodable event: {err}", file=sys.stderr)
            return
        with lock:
            note("events")
        if not a.summary:
            print(json.dumps({"channel": "events", **e}), flush=True)

    def counter(kind: str):
        def cb(_sample) -> None:
            with lock:
                note(kind)

        return cb

    with zenoh.open(conf) as session:
        subs = [
            session.declare_subscriber(f"mrfa/{a.array}/sensors", on_sensors),
            session.declare_subscriber(f"mrfa/{a.array}/events", on_events),
            session.declare_subscriber(f"mrfa/{a.array}/presence/*", counter("presence")),
            session.declare_subscriber(f"mrfa/{a.array}/command", counter("command")),
        ]
        start = time.monotonic()
        while time.monotonic() - start < a.duration:
            time.sleep(1.0)
            if a.summary:
                with lock:
                    gap = max_gap[0] if last_at[0] is None else max(max_gap[0], time.monotonic() - last_at[0])
                    line = {k: stats[k] for k in ("sensors", "presence", "command", "events")}
                print(json.dumps({"t_s": round(time.monotonic() - start, 1), **line, "longest_gap_s": round(gap, 3)}), flush=True)
        del subs
    with lock:
        silent_tail = 0.0 if last_at[0] is None else time.monotonic() - last_at[0]
        summary = {**stats, "longest_gap_s": round(max(max_gap[0], silent_tail), 3), "duration_s": a.duration}
    print(json.dumps({"summary": summary}), flush=True)
    return 0 if stats["sensors"] > 0 and stats["decode_errors"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
