"""The Python runtime against the Rust contract, without processes.

usage: python tests/python_contract.py LAYOUTS.json

LAYOUTS.json is what `quadbench layouts` prints: the Rust side's every wire type with each
field's name, offset, size and type. Each ctypes mirror of `quadbench.wire` must agree on all of
it; a mirror with a field missing must be caught by the same comparison. Then the role views, and
the fault arithmetic that must round as Rust does.
"""

import ctypes
import json
import sys

from quadbench import faults, runtime, wire
from quadbench.runtime import Tick

SCALARS = {"u64": ctypes.c_uint64, "u32": ctypes.c_uint32, "u16": ctypes.c_uint16, "f64": ctypes.c_double}
BY_RUST_NAME = {cls.__name__: cls for cls in wire.ALL}
BY_RUST_NAME["FrameHeader"] = wire.FrameHeader


def ctype_of(rust):
    """The ctypes type a Rust field type must be mirrored by."""
    if rust.startswith("["):
        inner, n = rust[1:-1].split(";")
        return ctype_of(inner.strip()) * int(n)
    if rust in SCALARS:
        return SCALARS[rust]
    return BY_RUST_NAME[rust]


def same_type(a, b):
    if a is b:
        return True
    if hasattr(a, "_length_") and hasattr(b, "_length_"):
        return a._length_ == b._length_ and same_type(a._type_, b._type_)
    return False


def differences(cls, layout):
    """What differs between a mirror and the Rust layout (empty when they agree)."""
    out = []
    if cls.type_name() != layout["type_name"]:
        out.append(f"type name {cls.type_name()} != {layout['type_name']}")
    if ctypes.sizeof(cls) != layout["size"]:
        out.append(f"size {ctypes.sizeof(cls)} != {layout['size']}")
    if ctypes.alignment(cls) > layout["align"]:
        out.append(f"alignment {ctypes.alignment(cls)} > {layout['align']}")
    names = [f[0] for f in cls._fields_]
    if names != [f["name"] for f in layout["fields"]]:
        out.append(f"fields {names} != {[f['name'] for f in layout['fields']]}")
    for f in layout["fields"]:
        ours = getattr(cls, f["name"], None)
        if ours is None:
            continue
        if ours.offset != f["offset"] or ours.size != f["size"]:
            out.append(f"{f['name']}: offset/size {ours.offset}/{ours.size} != {f['offset']}/{f['size']}")
        declared = dict(cls._fields_)[f["name"]]
        if not same_type(declared, ctype_of(f["type"])):
            out.append(f"{f['name']}: type {declared} does not mirror {f['type']}")
    return out


def main(path):
    with open(path) as f:
        layouts = json.load(f)
    assert [t["rust"] for t in layouts] == [c.__name__ for c in wire.ALL], "the same types, in the same order"
    for cls, layout in zip(wire.ALL, layouts):
        d = differences(cls, layout)
        assert not d, f"{cls.__name__}: {d}"
    print(f"{len(layouts)} wire types agree with the Rust layouts")

    # The comparison catches a mirror with a field missing (and so does iceoryx2: the size).
    class Broken(ctypes.Structure):
        _fields_ = [f for f in wire.EstimateSample._fields_ if f[0] != "yaw_err"]

        @staticmethod
        def type_name():
            return "quadbench.Estimate.v8"

    estimate = next(t for t in layouts if t["rust"] == "EstimateSample")
    d = differences(Broken, estimate)
    assert any("size" in x for x in d) and any("fields" in x for x in d), d

    # Views: the controller's has the reference and no disturbance; the plant's the reverse;
    # the drifted period is computed as Rust computes it.
    t = wire.TickSample(tick=7, t_ns=7_000_000, period_ns=1_000_000)
    t.reference.pos_m[0] = 1.0
    t.disturbance.force_world_n[0] = 0.5
    t.faults.roles[2].drift_ppm = 100.0
    c = Tick(t, 2)
    p = Tick(t, 0)
    assert c.disturbance is None and c.reference.pos_m[0] == 1.0, repr(c)
    assert p.reference is None and p.disturbance.force_world_n[0] == 0.5, repr(p)
    assert c.period_s == 1e-3 * (1.0 + 1e-4) and p.period_s == 1e-3
    assert "disturbance" not in repr(c) and "faults" not in repr(c)

    # Rust's f64::round: halves away from zero, and no double rounding below a half.
    for x, r in [(2.5, 3.0), (-2.5, -3.0), (0.49999999999999994, 0.0), (1.4999999999999998, 1.0), (-0.5, -1.0)]:
        assert faults._round_half_away(x) == r, (x, faults._round_half_away(x))

    # A link delays, holds and cuts as the Rust one does.
    link = faults.Link(wire.MeasurementSample)
    nominal, sensor = wire.LinkDirective(), wire.SensorDirective()
    try:
        link.resolve(0, nominal, sensor)
        raise AssertionError("must wait")
    except faults.Wait:
        pass
    for k in range(10):
        link.push(wire.MeasurementSample(tick=k))
    s = link.resolve(9, wire.LinkDirective(lag_ticks=3), sensor)
    assert (s.tick, s.status) == (6, wire.status.DELAYED_INPUT)
    s = link.resolve(10, wire.LinkDirective(mode=wire.MODE_HOLD, cause=1), sensor)
    assert (s.tick, s.status) == (6, wire.status.DELAYED_INPUT | wire.status.STALE_INPUT)
    try:
        link.resolve(12, nominal, sensor)
        raise AssertionError("must wait")
    except faults.Wait:
        pass
    # A controller cannot open the true state (nor publish as the plant): refused before
    # anything is opened, like the Rust runtime's InputOf/OutputOf bounds.
    rt = runtime.Runtime.__new__(runtime.Runtime)  # the policy alone: no bus is needed to refuse
    rt.role = "controller"
    for attempt in (lambda: rt.input(wire.StateSample), lambda: rt.output(wire.MeasurementSample)):
        try:
            attempt()
            raise AssertionError("must be refused")
        except runtime.RuntimeError as e:
            assert "the controller cannot" in str(e), e
    del rt
    print("views, rounding and links agree with the Rust runtime; the controller cannot open the state")

    # Array fields take plain lists, by keyword and by assignment; a shorter list leaves the
    # rest zero, a longer one is refused by name (ctypes alone takes only its own array type).
    c = wire.CommandSample(tick=3, level=1, rotor_cmd=[650.0] * 4)
    assert list(c.rotor_cmd) == [650.0] * 4 + [0.0] * (wire.MAX_ROTORS - 4), list(c.rotor_cmd)
    c.torque_nm = [0.1, 0.2, 0.3]
    c.rc_us = (1500, 1500, 1000, 1500)
    assert list(c.torque_nm) == [0.1, 0.2, 0.3] and c.rc_us[2] == 1000 and c.rc_us[4] == 0
    try:
        wire.CommandSample(rotor_cmd=[1.0] * (wire.MAX_ROTORS + 1))
        raise AssertionError("a list longer than the field must be refused")
    except ValueError as e:
        assert "CommandSample.rotor_cmd takes at most" in str(e), e
    print("array fields take plain lists")

    # Each role's tick, as `lockstep::roles` writes it: the plant integrates the previous tick with
    # its command, then outputs, its state flagged with the command's input flags and DOWN; the
    # estimator is fed back before it steps; the controller steps.
    from quadbench import roles

    calls = []

    class Plant:
        def advance(self, tick, command):
            calls.append(("advance", tick.tick, command.tick))

        def output(self, tick):
            calls.append(("output", tick.tick))
            return wire.StateSample(tick=tick.tick), wire.MeasurementSample(tick=tick.tick)

    class Estimator:
        def feedback(self, tick, command):
            calls.append(("feedback", tick.tick, command.tick))

        def step(self, tick, measurement):
            calls.append(("estimate", tick.tick, measurement.tick))
            return wire.EstimateSample(tick=tick.tick)

    class Controller:
        def step(self, tick, estimate):
            calls.append(("command", tick.tick, estimate.tick))
            return wire.CommandSample(tick=tick.tick)

    t4, t5 = (Tick(wire.TickSample(tick=k, period_ns=1_000_000), 0) for k in (4, 5))
    late = wire.CommandSample(tick=4, status=wire.status.DELAYED_INPUT | wire.status.DOWN | wire.status.STALLED)
    state, _ = roles.plant_tick(Plant(), (t4, late), t5)
    assert state.status == wire.status.DELAYED_INPUT | wire.status.DOWN, state.status
    state, _ = roles.plant_tick(Plant(), None, t4)
    assert state.status == 0
    roles.estimator_tick(Estimator(), (t4, wire.CommandSample(tick=4)), t5, wire.MeasurementSample(tick=5))
    roles.estimator_tick(Estimator(), None, t4, wire.MeasurementSample(tick=4))
    roles.controller_tick(Controller(), t5, wire.EstimateSample(tick=5))
    assert calls == [
        ("advance", 4, 4), ("output", 5), ("output", 4),
        ("feedback", 4, 4), ("estimate", 5, 5), ("estimate", 4, 4),
        ("command", 5, 5),
    ], calls
    print("each role's tick runs the steps of lockstep::roles in its order")


if __name__ == "__main__":
    main(sys.argv[1])
