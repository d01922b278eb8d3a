#!/usr/bin/env python3
"""Fixtures for the CommonRoad adapter: small scenarios in the CommonRoad 2020a XML layout
(the layout of the US-101 scenarios of CommonRoad/commonroad-reachable-set), designed so that
the Rust tests (tests/commonroad.rs) check the parsed values against numbers worked out by
hand.

Written into tests/fixtures/commonroad/ (run from the crate directory:
`python3 scripts/commonroad_fixtures.py`; standard library only):

- highway.xml: timeStepSize 0.1 s (10 Hz), benchmarkID "ZAM_Fixture-1_1_T-1";
  - lanelet 100: leftBound y = 3.5, rightBound y = 0 at x = 0, 50, 100 (centreline y = 1.75),
    successor 101, laneletType "highway";
  - lanelet 101: leftBound y = 0, rightBound y = -3.5 at x = 0, 50, 100 (centreline y = -1.75);
  - obstacle 1, car 4.5 x 1.8 m: time steps 0..39, x = 10 + 2 t, y = 1.75, orientation 0,
    velocity 20 m/s, acceleration 0 (20 m/s at 0.1 s per step = 2 m per step);
  - obstacle 2, truck 12 x 2.5 m: time steps 0..39, x = 1.5 t, y = -1.75, orientation 0,
    velocity 15 m/s, no acceleration element;
  - obstacle 3, pedestrian (circle shape, no rectangle): time steps 10..14, x = 50,
    y = 5 + 0.1 (t - 10), orientation 1.5708, velocity 1 m/s;
  - one staticObstacle (not a track), one planningProblem (ignored).
- second.xml: the same layout with timeStepSize 0.1, obstacle 7 (car, time steps 0..35,
  x = 3 t, y = 0, velocity 30 m/s) only, no lanelet and no benchmarkID (scene id: the stem).
"""
import pathlib

OUT = pathlib.Path(__file__).resolve().parent.parent / "tests" / "fixtures" / "commonroad"


def point(x, y, indent):
    p = " " * indent
    return (
        f"{p}<point>\n{p}  <x>{x}</x>\n{p}  <y>{y}</y>\n{p}</point>\n"
    )


def lanelet(lid, left_y, right_y, successor=None, kind=None):
    s = f'  <lanelet id="{lid}">\n    <leftBound>\n'
    for x in (0, 50, 100):
        s += point(x, left_y, 6)
    s += "    </leftBound>\n    <rightBound>\n"
    for x in (0, 50, 100):
        s += point(x, right_y, 6)
    s += "    </rightBound>\n"
    if successor is not None:
        s += f'    <successor ref="{successor}"/>\n'
    if kind is not None:
        s += f"    <laneletType>{kind}</laneletType>\n"
    return s + "  </lanelet>\n"


def state(tag, t, x, y, orientation, velocity, acceleration, indent):
    p = " " * indent
    s = f"{p}<{tag}>\n{p}  <position>\n" + point(x, y, indent + 4) + f"{p}  </position>\n"
    s += f"{p}  <orientation>\n{p}    <exact>{orientation}</exact>\n{p}  </orientation>\n"
    s += f"{p}  <time>\n{p}    <exact>{t}</exact>\n{p}  </time>\n"
    s += f"{p}  <velocity>\n{p}    <exact>{velocity}</exact>\n{p}  </velocity>\n"
    if acceleration is not None:
        s += f"{p}  <acceleration>\n{p}    <exact>{acceleration}</exact>\n{p}  </acceleration>\n"
    return s + f"{p}</{tag}>\n"


def obstacle(oid, kind, shape, steps, pos, orientation, velocity, acceleration):
    s = f'  <dynamicObstacle id="{oid}">\n    <type>{kind}</type>\n    <shape>\n'
    if shape[0] == "rectangle":
        s += (
            f"      <rectangle>\n        <length>{shape[1]}</length>\n"
            f"        <width>{shape[2]}</width>\n      </rectangle>\n"
        )
    else:
        s += f"      <circle>\n        <radius>{shape[1]}</radius>\n      </circle>\n"
    s += "    </shape>\n"
    first, *rest = steps
    s += state("initialState", first, *pos(first), orientation, velocity, acceleration, 4)
    s += "    <trajectory>\n"
    for t in rest:
        s += state("state", t, *pos(t), orientation, velocity, acceleration, 6)
    s += "    </trajectory>\n  </dynamicObstacle>\n"
    return s


def fmt(v):
    """Short exact decimal text of a multiple of 0.1 (no float noise)."""
    return f"{v:.1f}".rstrip("0").rstrip(".") if abs(v - round(v, 1)) < 1e-12 else repr(v)


def scenario(attrs, body):
    return (
        '<?xml version="1.0" ?>\n'
        f'<commonRoad commonRoadVersion="2020a" {attrs}>\n'
        "  <location>\n    <geoNameId>0</geoNameId>\n  </location>\n"
        + body
        + "</commonRoad>\n"
    )


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    body = lanelet(100, 3.5, 0, successor=101, kind="highway")
    body += lanelet(101, 0, -3.5)
    body += obstacle(
        1, "car", ("rectangle", 4.5, 1.8), range(40),
        lambda t: (fmt(10 + 2 * t), 1.75), 0, 20, 0,
    )
    body += obstacle(
        2, "truck", ("rectangle", 12, 2.5), range(40),
        lambda t: (fmt(1.5 * t), -1.75), 0, 15, None,
    )
    body += obstacle(
        3, "pedestrian", ("circle", 0.4), range(10, 15),
        lambda t: (50, fmt(5 + 0.1 * (t - 10))), 1.5708, 1, None,
    )
    body += (
        '  <staticObstacle id="9">\n    <type>parkedVehicle</type>\n    <shape>\n'
        "      <rectangle>\n        <length>4</length>\n        <width>2</width>\n"
        "      </rectangle>\n    </shape>\n    <initialState>\n      <position>\n"
        + point(80, 5, 8)
        + "      </position>\n      <orientation>\n        <exact>0</exact>\n"
        "      </orientation>\n      <time>\n        <exact>0</exact>\n      </time>\n"
        "    </initialState>\n  </staticObstacle>\n"
    )
    body += (
        '  <planningProblem id="50">\n    <initialState>\n      <time>\n'
        "        <exact>0</exact>\n      </time>\n    </initialState>\n  </planningProblem>\n"
    )
    (OUT / "highway.xml").write_text(
        scenario('benchmarkID="ZAM_Fixture-1_1_T-1" timeStepSize="0.1"', body)
    )
    second = obstacle(
        7, "car", ("rectangle", 4, 1.7), range(36), lambda t: (3 * t, 0), 0, 30, 0
    )
    (OUT / "second.xml").write_text(scenario('timeStepSize="0.1"', second))


if __name__ == "__main__":
    main()
