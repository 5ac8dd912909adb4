"""Reads a run's recordings with independent tools and checks them against its summary.json.

    python3 tests/verify_recordings.py RUN.mcap RUN.rrd summary.json [--partial]

- MCAP: the `mcap` and `mcap-protobuf-support` packages decode every message of every channel;
  the tracking errors recomputed from the decoded `/tracking_error` messages give the summary's
  RMS and max errors.
- .rrd: rerun-sdk 0.36.3 queries `/errors/position` on the `sim_time` index; it has one row per
  tick and the same values as the MCAP.

With --partial (a run that was stopped early) the numbers are checked for consistency only.
With --expect-event=TEXT (repeatable), an event containing TEXT must be in the MCAP's
`/events` and in the .rrd's `/events` text log.
Exits non-zero with a message on the first mismatch.
"""

import json
import math
import sys
from collections import Counter

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

EXPECTED_TOPICS = {
    "/state", "/measurement", "/estimate", "/command", "/reference",
    "/disturbance", "/tracking_error", "/timing", "/tf", "/events",
}


def fail(msg):
    print(f"verify_recordings: {msg}", file=sys.stderr)
    sys.exit(1)


def close(a, b, rel=1e-12):
    return math.isclose(a, b, rel_tol=rel, abs_tol=1e-15)


def read_mcap(path):
    counts = Counter()
    errors = {}  # tick -> (t_s, x, y, z)
    metadata = {}
    events = []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for record in reader.iter_metadata():
            metadata[record.name] = dict(record.metadata)
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            if channel.topic == "/tracking_error":
                errors[decoded.tick] = (message.log_time * 1e-9, decoded.x_m, decoded.y_m, decoded.z_m)
            elif channel.topic == "/events":
                events.append(f"[{decoded.name}] {decoded.message}")
    return counts, errors, metadata, events


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    partial = "--partial" in sys.argv
    mcap_path, rrd_path, summary_path = args
    with open(summary_path) as f:
        summary = json.load(f)

    expected_events = [a.split("=", 1)[1] for a in sys.argv[1:] if a.startswith("--expect-event=")]
    counts, errors, metadata, events = read_mcap(mcap_path)
    for text in expected_events:
        if not any(text in e for e in events):
            fail(f"no MCAP event contains {text!r}; events: {events[:20]}")
    missing = EXPECTED_TOPICS - set(counts)
    if missing:
        fail(f"channels missing from the MCAP: {sorted(missing)}")
    ticks = summary["ticks"]
    for topic in EXPECTED_TOPICS - {"/events"}:
        if counts[topic] != ticks:
            fail(f"{topic}: {counts[topic]} messages, summary says {ticks} ticks")
    if counts["/events"] < 1:
        fail("no event in /events")
    meta = metadata.get("quadbench")
    if not meta or meta.get("scenario") != summary["scenario"] or meta.get("seed") != str(summary["seed"]):
        fail(f"metadata does not match the summary: {meta}")

    settle = summary["settle_s"]
    window = [v for v in errors.values() if v[0] >= settle]
    if window and not partial:
        for i, axis in enumerate("xyz", start=1):
            rms = math.sqrt(sum(v[i] ** 2 for v in window) / len(window))
            peak = max(abs(v[i]) for v in window)
            if not close(rms, summary["rms_error_m"][axis], 1e-9):
                fail(f"RMS {axis}: MCAP gives {rms}, summary {summary['rms_error_m'][axis]}")
            if not close(peak, summary["max_error_m"][axis]):
                fail(f"max {axis}: MCAP gives {peak}, summary {summary['max_error_m'][axis]}")

    from rerun.experimental import RrdReader

    df = RrdReader(rrd_path).stream().collect().reader(index="sim_time", contents="/errors/position").to_pandas()
    column = [c for c in df.columns if "Scalars:scalars" in c or c.endswith(":scalars")]
    if not column:
        fail(f"no scalars column in the .rrd query: {list(df.columns)}")
    values = df[column[0]].dropna()
    if len(values) != ticks:
        fail(f".rrd /errors/position has {len(values)} rows, summary says {ticks} ticks")
    mcap_rows = [errors[k] for k in sorted(errors)]
    for row, (_t, x, y, z) in zip(values, mcap_rows):
        rx, ry, rz = (float(v) for v in row)
        if (rx, ry, rz) != (x, y, z):
            fail(f".rrd row {(rx, ry, rz)} differs from MCAP {(x, y, z)}")
    if expected_events:
        logs = RrdReader(rrd_path).stream().collect().reader(index="event", contents="/events").to_pandas()
        text_columns = [c for c in logs.columns if c.endswith(":text")]
        if not text_columns:
            fail(f"no text column in the .rrd /events: {list(logs.columns)}")
        lines = [str(v[0] if hasattr(v, "__len__") and not isinstance(v, str) else v)
                 for v in logs[text_columns[0]].dropna()]
        for text in expected_events:
            if not any(text in line for line in lines):
                fail(f"no .rrd event contains {text!r}; events: {lines[:20]}")
    print(f"ok: {sum(counts.values())} MCAP messages in {len(counts)} channels, {len(values)} .rrd rows")


if __name__ == "__main__":
    main()
