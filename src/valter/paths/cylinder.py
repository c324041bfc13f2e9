"""Scan paths around an upright cylinder, written as VAL-II programs the emulator runs.

Geometry (the project's choice, reachable by the PUMA 560; see docs/val2-subset.md):

- The cylinder (rod) stands upright: base centre ``(x, y, z)`` mm in WORLD, ``radius`` and
  ``height`` mm.
- The flange is held above the rod's axis with the approach axis vertical, pointing down
  (A = 90, parallel to the rod). The tool is an L-shaped bracket: it reaches down beside the
  rod by ``reach_mm`` along the tool z axis and sideways by ``radius + standoff_mm`` along the
  tool x axis, where the probe face (the tool point) sits. The TOOL transform is
  ``(radius + standoff, 0, reach, 90, -90, 0)``: no rotation relative to the flange.
- The probe's beam points from the probe face back to the flange axis, i.e. at the rod's
  axis: direction :data:`BEAM_TOOL` = (-1, 0, 0) in the TOOL frame, always normal to the
  rod's surface.
- With A = 90 the probe sits at the angle ``phi = O + 90 - T`` (degrees, about the
  vertical from WORLD +X) around the rod, so a turn of T sweeps the probe around the rod
  while the arm holds still and only joint 6 turns: each circle is a T sweep from -180 to
  180, and a spiral needs T beyond 180. O is fixed per path (:func:`balanced_o`) so that
  joint 6 stays within [-180, 180] over a circle, inside its default limits.

Two paths: (a) ``rings`` uniformly spaced circles scanned in alternating directions
(T -180 -> 180, then 180 -> -180 one ring higher), joined by short vertical moves into one
continuous MOVES path (the seed's alternative, which runs through); (b) a continuous spiral
whose T keeps increasing: the program commands T beyond 180, which VAL-II re-assigns into
[-180, 180], so at every crossing the tool turns 360 - step degrees backwards (the seed's
failure). Both are consecutive MOVES through via-points (continuous path), written with the
commanded angles; the controller wraps them on LOAD.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from valter import workpiece
from valter.kinematics import ArmConfig, Location, Puma560, wrap_deg

BEAM_TOOL = (-1.0, 0.0, 0.0)
"""The probe's beam direction (unit vector) in the TOOL frame: from the probe face towards
the flange axis, i.e. at the rod's axis."""

TOOL_NAME = "probe"


@dataclass(frozen=True, slots=True)
class Cylinder:
    """An upright cylinder: base centre (mm, WORLD), radius and height (mm)."""

    base: tuple[float, float, float] = (500.0, 150.0, 200.0)
    radius: float = 40.0
    height: float = 200.0

    def __post_init__(self) -> None:
        if len(self.base) != 3 or not all(math.isfinite(v) for v in self.base):
            raise ValueError(f"cylinder base must be 3 finite numbers (mm), got {self.base!r}")
        for name in ("radius", "height"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"cylinder {name} = {value!r}; it must be > 0 mm")

    def workpiece(self) -> workpiece.Cylinder:
        """The same rod as a :class:`valter.workpiece.Cylinder` (axis +Z in WORLD, mm): the
        geometry model the ultrasound simulator and the gateway use."""
        return workpiece.Cylinder(self.base, (0.0, 0.0, 1.0), self.radius, self.height)


@dataclass(frozen=True, slots=True)
class ScanProgram:
    """A generated scan: the program text, its name, the tool and the via-points in order.

    ``points`` are the commanded locations (mm/deg, WORLD, T not wrapped) in path order;
    ``phi_deg`` the intended angle of each around the rod (unwrapped, degrees).
    """

    name: str
    text: str
    tool: Location
    points: tuple[Location, ...]
    phi_deg: tuple[float, ...]

    @property
    def filename(self) -> str:
        return f"{self.name.lower()}.v2"


def probe_tool(
    cylinder: Cylinder, standoff_mm: float = 20.0, reach_mm: float | None = None
) -> Location:
    """The TOOL transform placing the tool point at the probe face (mm/deg, flange frame).

    ``reach_mm`` (default: the cylinder's height + 100 mm) is how far the bracket reaches
    down below the flange; it must exceed the height so the flange clears the rod's top.
    """
    if not (math.isfinite(standoff_mm) and standoff_mm >= 0):
        raise ValueError(f"standoff_mm = {standoff_mm!r}; it must be >= 0 mm")
    reach = cylinder.height + 100.0 if reach_mm is None else reach_mm
    if not (math.isfinite(reach) and reach > cylinder.height):
        raise ValueError(
            f"reach_mm = {reach!r}; it must exceed the cylinder height {cylinder.height:g} mm"
        )
    return Location(cylinder.radius + standoff_mm, 0.0, reach, 90.0, -90.0, 0.0)


def probe_location(
    cylinder: Cylinder, standoff_mm: float, phi_deg: float, z_mm: float, o_deg: float = 0.0
) -> Location:
    """Tool-point location with the probe at ``phi_deg`` around the rod, height ``z_mm``.

    A = 90 and T = O + 90 - phi (not wrapped: the caller decides what it commands).
    """
    bx, by, _ = cylinder.base
    r = cylinder.radius + standoff_mm
    phi = math.radians(phi_deg)
    x, y = bx + r * math.cos(phi), by + r * math.sin(phi)
    return Location(x, y, z_mm, o_deg, 90.0, o_deg + 90.0 - phi_deg)


def balanced_o(cylinder: Cylinder, tool: Location, standoff_mm: float, config: str) -> float:
    """The O (degrees) that puts joint 6 at 0 when T = 0, so a T sweep from -180 to 180 keeps
    joint 6 within [-180, 180] (inside its default limits of +-266).

    With the approach vertical, joint 6 = T + c - O where c depends on where the rod stands;
    c is read off the inverse kinematics at mid-height. Raises the kinematics' error if the
    cylinder is out of the arm's reach.
    """
    z = cylinder.base[2] + 0.5 * cylinder.height
    loc = probe_location(cylinder, standoff_mm, 90.0, z)
    q = Puma560(tool=tool, wrist_limits=False).ik(loc, ArmConfig.parse(config))
    return round(wrap_deg(float(q[5])), 3)


def _heights(cylinder: Cylinder, count: int) -> list[float]:
    """``count`` uniformly spaced heights inside the rod, half a pitch from either end."""
    pitch = cylinder.height / count
    return [cylinder.base[2] + pitch * (k + 0.5) for k in range(count)]


def _scan_program(
    name: str,
    what: str,
    cylinder: Cylinder,
    standoff_mm: float,
    reach_mm: float | None,
    path: list[tuple[float, float]],
    *,
    speed: float,
    alter_mode: int | None,
    config: str,
) -> ScanProgram:
    """The program through the probe locations at each ``(T deg, z mm)`` of ``path``, O
    balanced for ``config`` (:func:`balanced_o`); ``what`` opens its comment."""
    tool = probe_tool(cylinder, standoff_mm, reach_mm)
    o = balanced_o(cylinder, tool, standoff_mm, config)
    phis = [o + 90.0 - t for t, _z in path]
    points = [
        probe_location(cylinder, standoff_mm, phi, z, o)
        for phi, (_t, z) in zip(phis, path, strict=True)
    ]
    comment = (
        f"{what}, around the cylinder at {cylinder.base} r {cylinder.radius:g} "
        f"h {cylinder.height:g} mm"
    )
    text = _program_text(
        name, comment, tool, points, speed=speed, alter_mode=alter_mode, config=config
    )
    return ScanProgram(name, text, tool, tuple(points), tuple(phis))


def _program_text(
    name: str,
    comment: str,
    tool: Location,
    points: list[Location],
    *,
    speed: float,
    alter_mode: int | None,
    config: str,
    approach_mm: float = 50.0,
) -> str:
    names = [f"p{i}" for i in range(len(points))]
    body = [
        f".PROGRAM {name}()",
        f"    ; {comment}",
        f"    TOOL {TOOL_NAME}",
        f"    {config}",
        f"    SPEED {speed:g} ALWAYS",
        f"    APPRO {names[0]}, {approach_mm:g}",
        f"    MOVES {names[0]}",
        "    BREAK",
    ]
    if alter_mode is not None:
        body.append(f"    ALTON {alter_mode}")
    body += [f"    MOVES {n}" for n in names[1:]]
    if alter_mode is not None:
        body.append("    ALTOFF")
    body += ["    BREAK", f"    DEPARTS {approach_mm:g}", ".END", ".LOCATIONS"]
    body.append(f"{TOOL_NAME} {_numbers(tool)}")
    body += [f"{n} {_numbers(p)}" for n, p in zip(names, points, strict=True)]
    body.append(".END")
    return "\n".join(body) + "\n"


def _numbers(loc: Location) -> str:
    return " ".join(f"{v:.3f}" for v in loc.as_tuple())


def _check(alter_mode: int | None, speed: float, counts: dict[str, tuple[int, int]]) -> None:
    """Validate the options; ``counts`` maps a name to (value, least allowed)."""
    if alter_mode is not None and alter_mode not in (0, 1, 2, 3):
        raise ValueError(f"alter_mode = {alter_mode!r}; allowed 0..3 (1 cumulative, 2 WORLD)")
    if not 0 < speed <= 100:
        raise ValueError(f"speed = {speed!r}; allowed (0, 100] percent")
    for name, (value, least) in counts.items():
        if not (isinstance(value, int) and value >= least):
            raise ValueError(f"{name} = {value!r}; it must be an integer >= {least}")


def circles_program(
    cylinder: Cylinder = Cylinder(),
    *,
    rings: int = 4,
    points_per_circle: int = 24,
    standoff_mm: float = 20.0,
    reach_mm: float | None = None,
    speed: float = 20.0,
    alter_mode: int | None = None,
    name: str = "CIRCLES",
    config: str = "FLIP",
) -> ScanProgram:
    """Uniformly spaced circles in alternating directions, joined into one MOVES path.

    Ring k sweeps T from -180 to 180 (k even) or back (k odd) in ``points_per_circle``
    steps; ``alter_mode`` (V+ bits) wraps the scan in ``ALTON mode`` ... ``ALTOFF``.
    ``config`` is the arm configuration keyword given before the first motion (FLIP keeps
    joint 4 near 0, within its default limits).
    """
    _check(alter_mode, speed, {"rings": (rings, 1), "points_per_circle": (points_per_circle, 3)})
    path: list[tuple[float, float]] = []
    step = 360.0 / points_per_circle
    for k, z in enumerate(_heights(cylinder, rings)):
        ts = [-180.0 + step * i for i in range(points_per_circle + 1)]
        path += [(t, z) for t in (ts if k % 2 == 0 else reversed(ts))]
    what = f"{rings} circles, alternating, {points_per_circle} steps each"
    return _scan_program(
        name, what, cylinder, standoff_mm, reach_mm, path, speed=speed, alter_mode=alter_mode,
        config=config,
    )  # fmt: skip


def spiral_program(
    cylinder: Cylinder = Cylinder(),
    *,
    turns: int = 4,
    points_per_turn: int = 24,
    standoff_mm: float = 20.0,
    reach_mm: float | None = None,
    speed: float = 20.0,
    alter_mode: int | None = None,
    name: str = "SPIRAL",
    config: str = "FLIP",
    start_t_deg: float = -175.0,
) -> ScanProgram:
    """A continuous spiral: T increases from ``start_t_deg`` by 360 per turn while z rises.

    The commanded T goes beyond 180 (written unwrapped); VAL-II stores it wrapped, so each
    crossing of 180 becomes a backwards turn of 360 - 360/points_per_turn degrees.
    """
    _check(alter_mode, speed, {"turns": (turns, 1), "points_per_turn": (points_per_turn, 3)})
    heights = _heights(cylinder, turns + 1)
    bottom, top = heights[0], heights[-1]
    count = turns * points_per_turn
    step = 360.0 / points_per_turn
    path = [(start_t_deg + step * i, bottom + (top - bottom) * i / count) for i in range(count + 1)]
    what = f"spiral, {turns} turns, {points_per_turn} steps per turn"
    return _scan_program(
        name, what, cylinder, standoff_mm, reach_mm, path, speed=speed, alter_mode=alter_mode,
        config=config,
    )  # fmt: skip
