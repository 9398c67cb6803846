"""Print an MRFA array's sensor frames over iceoryx2 shared memory (one host).

    mrfa up mrfa-1                                   # iceoryx2 is the default transport
    python iceoryx2_sensors.py mrfa-1 [--duration 10] [--summary]

Opens the publish-subscribe service mrfa/{array}/sensors in the array's own namespace (the
iceoryx2 config's global.prefix is mrfa{h:08x}_ with h the FNV-1a hash of the instance name) with
the payload type iceoryx2 checks, mrfa::SensorFrame, laid out as docs/wire.md says. Polls: the
array's wake-up event services are for its own processes; a ground station just reads.
"""

import argparse
import json
import sys
import time

import iceoryx2 as iox2

import mrfa_wire


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("array", help="array instance name (mrfa status lists them)")
    ap.add_argument("--duration", type=float, default=10.0, help="seconds to listen")
    ap.add_argument("--summary", action="store_true", help="counts once a second instead of every frame")
    a = ap.parse_args()

    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    h = mrfa_wire.fnv1a32(a.array)
    config = iox2.config.default()
    config.global_cfg.prefix = iox2.FileName.new(f"mrfa{h:08x}_")
    node = iox2.NodeBuilder.new().config(config).create(iox2.ServiceType.Ipc)
    # `open`, not `create`: the plant created the service; open takes its settings as they are.
    service = node.service_builder(iox2.ServiceName.new(f"mrfa/{a.array}/sensors")).publish_subscribe(mrfa_wire.SensorFrame).open()
    subscriber = service.subscriber_builder().buffer_size(64).create()

    stats = {"sensors": 0, "foreign": 0, "first_tick": None, "last_tick": None}
    start = last_print = time.monotonic()
    while time.monotonic() - start < a.duration:
        sample = subscriber.receive()
        if sample is None:
            time.sleep(0.001)
        while sample is not None:
            frame = sample.payload().contents
            if frame.header.array_hash != h or frame.header.wire_version != mrfa_wire.WIRE_VERSION:
                stats["foreign"] += 1
            else:
                stats["sensors"] += 1
                stats["first_tick"] = frame.tick if stats["first_tick"] is None else stats["first_tick"]
                stats["last_tick"] = frame.tick
                if not a.summary:
                    print(json.dumps({"channel": "sensors", **frame.as_dict()}), flush=True)
            del sample
            sample = subscriber.receive()
        if a.summary and time.monotonic() - last_print >= 1.0:
            last_print = time.monotonic()
            print(json.dumps({"t_s": round(last_print - start, 1), "sensors": stats["sensors"]}), flush=True)
    print(json.dumps({"summary": {**stats, "duration_s": a.duration}}), flush=True)
    return 0 if stats["sensors"] > 0 else 1


if __name__ == "__main__":
    sys.exit(main())
