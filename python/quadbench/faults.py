"""Faults as the runtime applies them, line for line the Rust `lockstep::faults`.

The orchestrator decides every fault from the scenario's seed and writes the decision for tick
`k` into tick `k`'s clock sample. The consumer's end of each link (`Link`) turns it into the
sample the component sees: this tick's, an earlier one (delay, jitter, late), the last one again
(drop, producer down) or a zero sample (thrust cut), with sensor faults on the measurement link.
A stalled role repeats its last output (`Repeat`). A Python component on this runtime so gets
every fault without knowing, bit for bit as a Rust one does.
"""

import math

from .wire import (
    CAUSE_DOWN,
    MODE_CUT,
    MODE_DELIVER,
    SENSOR_CHANNELS,
    CommandSample,
    EstimateSample,
    MeasurementSample,
    copy,
    status,
)

#: What a stalled producer repeats, restamped (Rust: `Sample::restamp_stalled`); the state is not.
_RESTAMPED = (MeasurementSample, EstimateSample, CommandSample)

#: Samples a link keeps, by tick (Rust: `HISTORY_TICKS`).
HISTORY_TICKS = 2048
_NONE = -1


class Wait(Exception):
    """The producer's sample of this tick has not arrived yet."""


class Lost(Exception):
    """The sample needed can never arrive: a newer one took its slot."""

    def __init__(self, needed, found):
        super().__init__(needed, found)
        self.needed, self.found = needed, found


def _round_half_away(x):
    """Rust's `f64::round`: halves away from zero (Python's `round` rounds them to even)."""
    t = float(math.trunc(x))
    if abs(x - t) >= 0.5:
        t += math.copysign(1.0, x)
    return t


def corrupt_measurement(m, sensor, memory):
    """Sensor faults on (x, y, z, psi, gyro p, q, r, accel x, y, z); `memory` holds each
    channel's last value (a stuck channel repeats it) and is updated. Untouched channels keep
    their exact bits."""
    channels = (*m.pos_world_m, m.yaw_rad, *m.gyro_body_rad_s, *m.accel_body_mps2)
    out = [0.0] * SENSOR_CHANNELS
    stuck = sensor.stuck_mask
    for i in range(SENSOR_CHANNELS):
        if stuck & (1 << i):
            out[i] = memory[i]
        else:
            v = channels[i]
            off = sensor.offset[i]
            if off != 0.0:
                v += off
            q = sensor.quantum[i]
            if q > 0.0:
                v = _round_half_away(v / q) * q
            out[i] = v
    memory[:] = out
    m.pos_world_m[0], m.pos_world_m[1], m.pos_world_m[2] = out[0], out[1], out[2]
    m.yaw_rad = out[3]
    for i in range(3):
        m.gyro_body_rad_s[i] = out[4 + i]
        m.accel_body_mps2[i] = out[7 + i]


class Link:
    """The consumer's end of one link: what arrived (by tick) and the last sample used."""

    def __init__(self, sample_type):
        self.type = sample_type
        self.ticks = [_NONE] * HISTORY_TICKS
        self.samples = [None] * HISTORY_TICKS
        self.last = None
        self.memory = [0.0] * SENSOR_CHANNELS
        self.first_tick = None
        self.corrupts = sample_type is MeasurementSample

    def push(self, sample):
        i = sample.tick % HISTORY_TICKS
        self.ticks[i] = sample.tick
        self.samples[i] = sample

    @staticmethod
    def drains(d):
        """Whether resolving may need samples not drained yet (a lagged or held link)."""
        return d.mode != MODE_DELIVER or d.lag_ticks > 0

    def _fresh(self, k):
        s = self.type()
        s.tick = k
        return s

    def resolve(self, k, d, sensor):
        """The sample the consumer uses at tick `k` under directive `d` (raises Wait or Lost)."""
        if self.first_tick is None:
            self.first_tick = k
        mode = d.mode
        if mode == MODE_CUT:
            s = self._fresh(k)
            s.status = status.STALE_INPUT | status.DOWN
            return s
        if mode == MODE_DELIVER and max(k - d.lag_ticks, 0) >= self.first_tick:
            src = k - d.lag_ticks
            i = src % HISTORY_TICKS
            t = self.ticks[i]
            if t != src:
                if t == _NONE or t < src:
                    raise Wait(src)
                raise Lost(src, t)
            s = copy(self.samples[i])
            if src != k:
                s.status |= status.DELAYED_INPUT
            if self.corrupts:
                corrupt_measurement(s, sensor, self.memory)
            self.last = s
            return s
        # Held, or lagged to before this end started: nothing new to use.
        s = copy(self.last) if self.last is not None else self._fresh(k)
        s.status |= status.STALE_INPUT | (status.DOWN if d.cause & CAUSE_DOWN else 0)
        return s


class Repeat:
    """A role's output under stalls: while stalled, its previous output again, restamped."""

    def __init__(self):
        self.last = None

    def apply(self, k, stalled, fresh):
        if stalled and self.last is not None and type(self.last) in _RESTAMPED:
            s = copy(self.last)
            s.tick = k
            s.status |= status.STALLED
            return s
        self.last = fresh
        return fresh
