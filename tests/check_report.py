"""Checks a run's report against its MCAP, read with the mcap project's own reader: every figure
parses as SVG, has its curves, and every point of every curve is a sample the MCAP holds.

    python check_report.py RUN_DIR

A curve names its source (`data-mcap`): `TOPIC.FIELD[i]` terms joined by ` + ` / ` - `,
`deg(..)`, `diff(..)` (the backward difference per second over the recorded ticks),
`yaw_rate(/state)` (ψ̇ = (q sin φ + r cos φ) / cos θ), `X;Y` (a path), and
`project(X, Y, Z)` (seen from the panel's azimuth and elevation). Its points are in page units;
the panel's `data-transform="sx tx sy ty"` maps data to the page (px = sx·x + tx,
py = ty − sy·y). Each point must be, in curve order, the value of some tick at or after the
previous point's to within a millionth of a pixel.

Prints one line per figure (`FILE: N panels, M curves, P points ok`) and exits 1 on the first
point that is not in the MCAP.
"""

import math
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

# A point matches a sample when it is within this many pixels of it, each way.
PIXELS = 1e-6
SVG = "{http://www.w3.org/2000/svg}"


def read(mcap: Path):
    by_topic = {}
    with open(mcap, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages():
            if channel.topic in ("/events", "/tf"):
                continue
            by_topic.setdefault(channel.topic, []).append(msg)
    ticks = [m.tick for m in by_topic["/reference"]]
    for topic, msgs in by_topic.items():
        if [m.tick for m in msgs] != ticks:
            raise SystemExit(f"{topic}: not one message per tick")
    return by_topic, ticks


class Source:
    def __init__(self, by_topic, ticks):
        self.by_topic, self.ticks = by_topic, ticks
        self.t_s = [m.t_ns * 1e-9 for m in by_topic["/reference"]]

    def field(self, ref: str):
        m = re.fullmatch(r"(/\w+)\.(\w+)(?:\[(\d+)\])?", ref)
        if not m:
            raise SystemExit(f"cannot read the source {ref!r}")
        topic, name, index = m.group(1), m.group(2), m.group(3)
        msgs = self.by_topic[topic]
        if index is None:
            return [float(getattr(x, name)) for x in msgs]
        i = int(index)
        return [float(getattr(x, name)[i]) if len(getattr(x, name)) > i else math.nan for x in msgs]

    def term(self, t: str):
        t = t.strip()
        if t.startswith("deg(") and t.endswith(")"):
            return [math.degrees(v) for v in self.term(t[4:-1])]
        if t.startswith("diff(") and t.endswith(")"):
            v = self.term(t[5:-1])
            period = [m.period_ns for m in self.by_topic["/reference"]]
            out = [math.nan]
            for k in range(1, len(v)):
                out.append((v[k] - v[k - 1]) / ((self.ticks[k] - self.ticks[k - 1]) * period[k] * 1e-9))
            return out
        if t == "yaw_rate(/state)":
            out = []
            for s in self.by_topic["/state"]:
                phi, theta = s.euler_rad[0], s.euler_rad[1]
                q, r = s.omega_body_rad_s[1], s.omega_body_rad_s[2]
                out.append((math.sin(phi) * q + math.cos(phi) * r) / math.cos(theta))
            return out
        return self.field(t)

    def expression(self, e: str):
        parts = re.split(r"\s([+-])\s", e)
        total = self.term(parts[0])
        for sign, t in zip(parts[1::2], parts[2::2]):
            v = self.term(t)
            total = [a + b if sign == "+" else a - b for a, b in zip(total, v)]
        return total

    def curve(self, e: str, panel):
        """The curve's (x, y) for every tick."""
        if e.startswith("project(") and e.endswith(")"):
            x, y, z = (self.expression(p) for p in e[8:-1].split(","))
            az = math.radians(float(panel.get("data-azimuth-deg")))
            el = math.radians(float(panel.get("data-elevation-deg")))
            sa, ca, se, ce = math.sin(az), math.cos(az), math.sin(el), math.cos(el)
            u = [-a * sa + b * ca for a, b in zip(x, y)]
            v = [c * ce - (a * ca + b * sa) * se for a, b, c in zip(x, y, z)]
            return u, v
        if ";" in e:
            a, b = e.split(";")
            return self.expression(a), self.expression(b)
        return self.t_s, self.expression(e)


def check(svg: Path, source: Source) -> str:
    root = ET.parse(svg).getroot()
    if root.tag != f"{SVG}svg":
        raise SystemExit(f"{svg.name}: not an SVG document")
    panels = [g for g in root.iter(f"{SVG}g") if g.get("class") == "panel"]
    curves = points = 0
    for panel in panels:
        sx, tx, sy, ty = (float(v) for v in panel.get("data-transform").split())
        lines = [p for p in panel.iter(f"{SVG}polyline") if p.get("class") == "curve"]
        if not lines:
            raise SystemExit(f"{svg.name}: panel {panel.get('data-title')!r} has no curve")
        for line in lines:
            name, e = line.get("data-name"), line.get("data-mcap")
            drawn = [tuple(float(c) for c in p.split(",")) for p in line.get("points").split()]
            data = [((px - tx) / sx, (ty - py) / sy) for px, py in drawn]
            if len(data) < 2:
                raise SystemExit(f"{svg.name}: {name} has {len(data)} points")
            xs, ys = source.curve(e, panel)
            k = 0
            for i, (x, y) in enumerate(data):
                while k < len(xs) and not (
                    abs(xs[k] - x) * abs(sx) <= PIXELS and abs(ys[k] - y) * abs(sy) <= PIXELS
                ):
                    k += 1
                if k == len(xs):
                    raise SystemExit(
                        f"{svg.name}: {panel.get('data-title')!r} / {name} ({e}): point {i} ({x!r}, {y!r}) "
                        f"is no sample of the MCAP at or after the previous point's"
                    )
            # The curve reaches the end of the run (a time series: its last tick).
            if xs is source.t_s and abs(data[-1][0] - xs[-1]) * abs(sx) > PIXELS:
                raise SystemExit(f"{svg.name}: {name} ends at {data[-1][0]} s, the run at {xs[-1]} s")
            curves += 1
            points += len(data)
    return f"{svg.name}: {len(panels)} panels, {curves} curves, {points} points ok"


def main() -> int:
    run = Path(sys.argv[1])
    mcaps = sorted(run.glob("*.mcap"))
    if len(mcaps) != 1:
        raise SystemExit(f"{run}: {len(mcaps)} MCAPs")
    source = Source(*read(mcaps[0]))
    figures = sorted((run / "report").glob("*.svg"))
    if not figures:
        raise SystemExit(f"{run}/report: no figures")
    for svg in figures:
        print(check(svg, source), flush=True)
        for line in [p for p in ET.parse(svg).getroot().iter(f"{SVG}polyline") if p.get("class") == "curve"]:
            print(f"  curve {svg.name} {line.get('data-name')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
