"""Renders a run's .rrd with Rerun's own viewer, headless (lavapipe, Mesa's software Vulkan), as
a person would first see it and view by view, and checks that every picture shows data.

    python render_views.py RUN.rrd OUT_DIR [VIEW,VIEW,...]

With the pinned viewer (rerun-sdk 0.36.3) each picture is `rerun --headless --screenshot-to`.
A newer one (0.37 on: the suite uses the newest from PyPI too) loads an .rrd through its own
in-process dataset server and fetches the chunks on demand, and `--screenshot-to` takes its
picture before they arrive (seen with 0.46.1: the cursor at +0.1 s, every series empty, the
events "Loading..."; a window fills in a moment later): with it, each picture is taken through
its control API (`rerun.Viewer`: spawn headless, open, wait, `save_screenshot`), as a person
looking at the window would see it once loaded.

Writes OUT_DIR/layout.png (the blueprint the .rrd opens on) and OUT_DIR/<view>.png for each
view of that layout (a blueprint with that view alone, on the same timeline and cursor), and
prints one line per picture with its share of coloured pixels. A list of views renders those
alone (no layout); `sensors` is only in the layout of runs with sensors (`mocap-wind`). Exit status 1 if a picture is
missing or shows no data. An empty view is not an empty picture (axes, grid, the gradient of
the 3D view, the table header of the events), so each kind of view is also rendered over an
entity path with nothing in it, the control: a view shows data when enough of its pixels differ
from its control's. The whole layout, which has no control, must have clearly more colour than
any control (the data is drawn in colour; an empty view is mostly grey).
"""

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb
from PIL import Image, ImageChops

# The views of recording/src/rrd.rs's blueprint: (file name, kind, name, origin).
VIEWS = [
    ("vehicle", rrb.Spatial3DView, "Vehicle", "/world"),
    ("tracking-error", rrb.TimeSeriesView, "Tracking error", "/errors"),
    ("attitude", rrb.TimeSeriesView, "Attitude", "/attitude"),
    ("commands", rrb.TimeSeriesView, "Commands", "/commands"),
    ("estimator", rrb.TimeSeriesView, "Estimator", "/estimator"),
    ("wind", rrb.TimeSeriesView, "Wind", "/wind"),
    ("timing", rrb.TimeSeriesView, "Timing", "/timing"),
    ("events", rrb.TextLogView, "Events", "/events"),
]
# Views only a run with sensors has (the blueprint's Sensors tab), and one with rotors (its
# Vehicle tab: rotor speeds against targets, battery, contact and saturation).
SENSOR_VIEWS = [
    ("sensors", rrb.TimeSeriesView, "Sensors", "/sensors"),
    ("rotors", rrb.TimeSeriesView, "Vehicle", "/vehicle"),
]
# An entity path the recording does not have: the controls.
NOTHING = "/nothing-logged-here"
# A view shows data when at least this share of its pixels differ from its control's...
MIN_CHANGED = 0.001
# ...but a text log's header alone differs from its control's by up to 0.0011 (the view's name);
# four rows of events make 0.006.
MIN_CHANGED_TEXT_LOG = 0.003
# ...each by more than this (of 255, the largest channel difference).
PIXEL_DIFFERENCE = 40
# The layout: at least this many times the largest coloured share of a control.
OVER_CONTROL = 3.0
WINDOW = "1600x1000"
# Pictures of one view taken before it counts as blank (see main).
ATTEMPTS = 5
# A pixel is "coloured" when its channels differ this much (grey ones do not).
SATURATION = 60
ICD = "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json"
VERSION = tuple(int(x) for x in rr.__version__.split(".")[:2])
# From 0.37 the viewer fetches an .rrd's chunks on demand (see the module's doc).
LAZY = VERSION >= (0, 37)
# A lazily loading viewer gets this long after `open` before its picture, s (more on a retry).
LOAD_S = 4.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# The recording's own entities are data; these are its blueprint's.
BLUEPRINT_ENTITIES = ("/__", "/blueprint_panel", "/container", "/selection_panel", "/time_panel", "/view", "/viewport")


def data_entities(rrd: Path) -> list[str]:
    stats = subprocess.run(["rerun", "rrd", "stats", str(rrd)], capture_output=True, text=True, timeout=120)
    listed = stats.stdout.split("Num chunks per entity", 1)[-1].splitlines()
    paths = [line.split(":")[0].strip() for line in listed if line.startswith("/")]
    return [p for p in paths if not p.startswith(BLUEPRINT_ENTITIES)]


def keeping_only(rrd: Path, out: Path, keep: str) -> Path:
    """The same file with every data entity but `keep` dropped (`rerun rrd filter`)."""
    kept = out / f"only{keep.replace('/', '-')}.rrd"
    drops = [arg for e in data_entities(rrd) if e != keep for arg in ("--drop-entity", e)]
    done = subprocess.run(["rerun", "rrd", "filter", str(rrd), *drops, "-o", str(kept)], capture_output=True, text=True)
    if done.returncode != 0 or not kept.is_file():
        raise SystemExit(f"rerun rrd filter failed:\n{done.stderr[-2000:]}")
    return kept


def without_data(rrd: Path, out: Path) -> Path:
    """The control of a lazily loading viewer: the same file, blueprint and all, with every data
    entity dropped (`rerun rrd filter`), so that each view is laid out as in the file, empty."""
    control = out / "control.rrd"
    drops = [arg for e in data_entities(rrd) for arg in ("--drop-entity", e)]
    if not drops:
        raise SystemExit(f"rerun rrd stats found no entities in {rrd}")
    done = subprocess.run(["rerun", "rrd", "filter", str(rrd), *drops, "-o", str(control)], capture_output=True, text=True)
    if done.returncode != 0 or not control.is_file():
        raise SystemExit(f"rerun rrd filter failed:\n{done.stderr[-2000:]}")
    return control


def slug(name: str) -> str:
    return name.lower().replace(" ", "-")


def shots_lazy(rrd: Path, out: Path, tag: str, wait_s: float) -> dict[str, Path]:
    """The file's own layout as the viewer opens it, and each view it shows, one picture each."""
    os.environ["VK_ICD_FILENAMES"] = ICD
    viewer = rr.Viewer.spawn(headless=True, port=free_port(), extra_args=["--window-size", WINDOW])
    pictures = {}
    try:
        viewer.open(str(rrd))
        time.sleep(wait_s)
        pictures["layout"] = out / f"{tag}layout.png"
        viewer.save_screenshot(str(pictures["layout"]))
        for view in viewer.get_state().views:
            png = out / f"{tag}{slug(view.name)}.png"
            try:
                viewer.save_screenshot(str(png), view_id=view.view_id)
            except ConnectionError:
                continue  # a view in a tab that is not in front is not drawn
            pictures[slug(view.name)] = png
    finally:
        viewer.quit()
    return pictures


def main_lazy(rrd: Path, out: Path) -> int:
    """A lazily loading viewer: the file's own layout and each view it shows, against the same
    file emptied of data."""
    control = without_data(rrd, out)
    empty = shots_lazy(control, out, "control-", LOAD_S)
    failed = 0
    for attempt in range(ATTEMPTS):
        shown = shots_lazy(rrd, out, "", LOAD_S * (1 + attempt))
        results = []
        for name, png in shown.items():
            if name not in empty:
                continue
            least = MIN_CHANGED_TEXT_LOG if name == "events" else MIN_CHANGED
            changed = changed_share(png, empty[name])
            results.append((name, changed, changed >= least))
        if all(ok for _, _, ok in results) or attempt == ATTEMPTS - 1:
            break
        print(f"attempt {attempt + 1}: {[n for n, _, ok in results if not ok]} blank, again")
    for name, changed, ok in results:
        failed += not ok
        print(f"{name}: {changed:.4f} of the pixels differ from the file emptied of data {'ok' if ok else 'BLANK'}")
    control.unlink()
    return 1 if failed or not results else 0


def screenshot(rrd: Path, png: Path, blueprint: Path | None) -> None:
    env = dict(os.environ, VK_ICD_FILENAMES=ICD)
    args = ["rerun", "--headless", "--window-size", WINDOW, "--screenshot-to", str(png), str(rrd)]
    if blueprint is not None:
        args.append(str(blueprint))
    done = subprocess.run(args, env=env, capture_output=True, text=True, timeout=180)
    if done.returncode != 0 or not png.is_file():
        raise SystemExit(f"rerun could not render {png.name} ({done.returncode}):\n{done.stderr[-2000:]}")


def share(image: Image.Image, counts) -> float:
    """The share of pixels (every other one, each way) `counts` is true of, leaving out the
    top right corner, where the viewer's start-up notices stack."""
    w, h = image.size
    pixels = image.load()
    hits = total = 0
    for y in range(0, h, 2):
        for x in range(0, w, 2):
            if x >= int(w * 0.78) and y < int(h * 0.4):
                continue
            total += 1
            hits += counts(pixels[x, y])
    return hits / max(total, 1)


def coloured_share(png: Path) -> float:
    return share(Image.open(png).convert("RGB"), lambda p: max(p) - min(p) > SATURATION)


def changed_share(png: Path, control: Path) -> float:
    diff = ImageChops.difference(Image.open(png).convert("RGB"), Image.open(control).convert("RGB")).convert("L")
    return share(diff, lambda p: p > PIXEL_DIFFERENCE)


def one_view_blueprint(view) -> rrb.Blueprint:
    # A text log view alone on a *following* (or explicitly paused) sim_time cursor is drawn
    # without rows by the 0.36 viewer (seen: the header only, with four events in the file; the
    # file's own layout, where it sits beside the others, shows them): that one view is rendered
    # with the time panel's play state left to the viewer.
    following = not isinstance(view, rrb.TextLogView)
    return rrb.Blueprint(
        view,
        rrb.TimePanel(timeline="sim_time", play_state="following" if following else None, state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


def render(rrd: Path, out: Path, name: str, view) -> Path:
    rbl = out / f"{name}.rbl"
    one_view_blueprint(view).save("quadbench", rbl)
    png = out / f"{name}.png"
    screenshot(rrd, png, rbl)
    rbl.unlink()
    return png


def main() -> int:
    rrd, out = Path(sys.argv[1]), Path(sys.argv[2])
    only = sys.argv[3].split(",") if len(sys.argv) > 3 else None
    views = [v for v in VIEWS + SENSOR_VIEWS if v[0] in only] if only else VIEWS
    if only and len(views) != len(only):
        raise SystemExit(f"unknown view in {only}; views: {[v[0] for v in VIEWS + SENSOR_VIEWS]}")
    out.mkdir(parents=True, exist_ok=True)
    print(f"viewer: rerun {rr.__version__}{' (chunks on demand: pictures through its control API)' if LAZY else ''}")
    if LAZY:
        if only:
            raise SystemExit("a lazily loading viewer is checked on the file's own layout only")
        return main_lazy(rrd, out)
    controls = {}
    for kind in sorted({v[1] for v in views}, key=lambda k: k.__name__):
        controls[kind] = render(rrd, out, f"control-{kind.__name__}", kind(name="control", origin=NOTHING))
        print(f"control {kind.__name__}: {coloured_share(controls[kind]):.4f} coloured")
    failed = 0
    if not only:
        screenshot(rrd, out / "layout.png", None)
        layout, most = coloured_share(out / "layout.png"), max(coloured_share(c) for c in controls.values())
        ok = layout >= OVER_CONTROL * most
        failed += not ok
        print(f"layout: {layout:.4f} coloured against {most:.4f} for the most colourful control {'ok' if ok else 'BLANK'}")
    # The pinned viewer takes its picture about a second after start, and a text log alone is
    # drawn only once its rows are loaded: where the converter put the events in a 25 MB file
    # varies from run to run, and with them late every picture was blank (seen: five in a row,
    # twice in CI). The events' view is rendered from the file with its events alone.
    events_only = keeping_only(rrd, out, "/events") if any(v[1] is rrb.TextLogView for v in views) else None
    if events_only is not None:
        controls[rrb.TextLogView] = render(events_only, out, "control-TextLogView", rrb.TextLogView(name="control", origin=NOTHING))
    for name, kind, title, origin in views:
        source = events_only if kind is rrb.TextLogView else rrd
        # The headless viewer takes its picture while the file may still be loading (seen: the
        # cursor at 32.8 s of a 40 s run, the events not yet in): a blank picture is taken
        # again, up to ATTEMPTS times, before it counts as blank.
        least = MIN_CHANGED_TEXT_LOG if kind is rrb.TextLogView else MIN_CHANGED
        for attempt in range(ATTEMPTS):
            changed = changed_share(render(source, out, name, kind(name=title, origin=origin)), controls[kind])
            if changed >= least:
                break
            print(f"{name}: attempt {attempt + 1} blank ({changed:.4f}), again")
        ok = changed >= least
        failed += not ok
        print(f"{name}: {changed:.4f} of the pixels differ from the empty {kind.__name__} {'ok' if ok else 'BLANK'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
