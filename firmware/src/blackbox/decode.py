"""Decodes a Betaflight blackbox log with betaflight-chirp-core's stdlib-only decoder (a port of
Blackbox Explorer's own) and prints what the testbench joins to its ticks: one JSON line (the
header's fields of note and the frame fields), then one line of integers per main frame.

Usage: python decode.py LOG00001.BFL
"""
import json
import sys

from betaflight_chirp_core import decoder

FIELDS = (
    ["loopIteration", "time"]
    + [f"gyroADC[{i}]" for i in range(3)]
    + [f"gyroUnfilt[{i}]" for i in range(3)]
    + [f"setpoint[{i}]" for i in range(4)]
    + [f"axis{t}[{i}]" for t in "PIDF" for i in range(3)]
    + [f"rcCommand[{i}]" for i in range(4)]
    + [f"motor[{i}]" for i in range(4)]
)


def main(path):
    raw = open(path, "rb").read()
    sessions = decoder.split_sessions(raw)
    frames, events, header = [], [], {}
    for start, end in sessions:
        log = decoder.FlightLogParser(raw, start, end)
        log.parse_header()
        log.parse_data()
        if not header:
            header = {k: log.sys_config.get(k) for k in ("firmwareVersion", "looptime", "pid_process_denom", "motorOutput")}
        names = log.main_field_names
        index = [names.index(f) if f in names else None for f in FIELDS]
        for frame in log.main_frames:
            frames.append([frame[i] if i is not None else 0 for i in index])
        events.extend(e.get("event") for e in log.events)
    header.update(fields=FIELDS, sessions=len(sessions), frames=len(frames), events=events)
    out = sys.stdout
    out.write(json.dumps(header) + "\n")
    for f in frames:
        out.write(" ".join(str(int(v)) for v in f) + "\n")


if __name__ == "__main__":
    main(sys.argv[1])
