"""Scenario files: TOML, validated into a `Scenario`, with errors that name the field.

A scenario is a story: the chair starts somewhere, the world holds
obstacles, a driver does something over time, and the expectations say what
a good controller must achieve. See src/hilbench/scenarios/README.md for the schema.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hilbench.world.geometry import Circle, Obstacle, Polygon, Segment

BUILTIN_DIR = Path(__file__).resolve().parent / "scenarios"
#: Longest run a scenario (or a campaign's override) may ask for: a day of sim time.
MAX_DURATION_S = 86_400.0
#: Largest magnitude of any number in a scenario: metres, seconds, parameters beyond it
#: are typing mistakes, and would overflow the geometry.
MAX_MAGNITUDE = 1e6
#: Largest seed (random generators take more; SQLite keys of campaigns take 63 bits).
MAX_SEED = 2**63 - 1


#: Longest scenario or campaign name: it becomes a folder name and a Zenoh key chunk.
MAX_NAME = 80
#: Characters a name may not hold: path separators, Zenoh wildcards and reserved signs.
_NAME_FORBIDDEN = frozenset("/\\*$?#")


def name_problem(name: str) -> str | None:
    """Why `name` cannot name a run (folder runs/<name>-seedN, Zenoh key hil/<name>-...),
    or None if it can."""
    if not name.strip():
        return "must not be empty"
    if len(name) > MAX_NAME or len(name.encode("utf-8", "surrogatepass")) > 3 * MAX_NAME:
        return f"is too long ({len(name)} characters; at most {MAX_NAME})"
    bad = sorted({c for c in name if c in _NAME_FORBIDDEN or not c.isprintable()})
    if bad:
        return (f"may not contain {', '.join(repr(c) for c in bad)} (it names folders and "
                "Zenoh keys)")
    if name[0] in ". " or name[-1] == " ":
        return "may not start with '.' or a space, or end with a space"
    try:
        name.encode("utf-8")
    except UnicodeEncodeError:
        return "is not valid text (UTF-8)"
    return None


class ScenarioError(ValueError):
    """A scenario file is unreadable or invalid; str() names the file and the field."""

    def __init__(self, path: Path | str, field: str, message: str) -> None:
        self.path, self.field, self.message = str(path), field, message
        where = f"{self.path}: {field}: " if field else f"{self.path}: "
        super().__init__(where + message)


@dataclass(frozen=True)
class Goal:
    """Reach a disc around (x, y) within `within` seconds of sim time."""

    x: float
    y: float
    radius: float
    within: float


@dataclass(frozen=True)
class Expectations:
    """What a good controller must achieve; None means not judged."""

    collision: bool = False
    min_clearance: float | None = None
    stop_clearance_min: float | None = None
    stop_clearance_max: float | None = None
    intention_preserved: bool = True
    transparency: bool = True
    dut_alive: bool = True
    goal: Goal | None = None


@dataclass(frozen=True)
class ChairSetup:
    x: float = 0.0
    y: float = 0.0
    heading: float = 0.0  # rad (files give degrees)
    length: float = 1.10
    width: float = 0.66
    parameters: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Scenario:
    """One validated scenario file."""

    name: str
    path: Path
    description: str
    duration: float
    chair: ChairSetup
    obstacles: tuple[Obstacle, ...]
    driver: Mapping[str, Any]
    expect: Expectations
    seed: int = 0
    faults: tuple[Mapping[str, Any], ...] = ()
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False)


class _Reader:
    """Typed access to a TOML table that reports the dotted path of a bad field."""

    def __init__(self, path: Path, table: Mapping[str, Any], where: str = "") -> None:
        self.path, self.table, self.where = path, table, where
        self.seen: set[str] = set()

    def _name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def fail(self, key: str, message: str) -> ScenarioError:
        return ScenarioError(self.path, self._name(key), message)

    def number(
        self, key: str, default: float | None = None, *, positive: bool = False, required=False
    ) -> float | None:
        self.seen.add(key)
        if key not in self.table:
            if required:
                raise self.fail(key, "is required (a number)")
            return default
        value = self.table[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, f"must be a number (got {value!r})")
        if not math.isfinite(value):
            raise self.fail(key, f"must be finite (got {value!r})")
        if abs(value) > MAX_MAGNITUDE:
            raise self.fail(key, f"must be between -{MAX_MAGNITUDE:g} and {MAX_MAGNITUDE:g} "
                                 f"(got {value!r})")
        if positive and value <= 0:
            raise self.fail(key, f"must be > 0 (got {value!r})")
        return float(value)

    def boolean(self, key: str, default: bool) -> bool:
        self.seen.add(key)
        value = self.table.get(key, default)
        if not isinstance(value, bool):
            raise self.fail(key, f"must be true or false (got {value!r})")
        return value

    def string(self, key: str, default: str) -> str:
        self.seen.add(key)
        value = self.table.get(key, default)
        if not isinstance(value, str):
            raise self.fail(key, f"must be a string (got {value!r})")
        return value

    def sub(self, key: str) -> _Reader:
        self.seen.add(key)
        value = self.table.get(key, {})
        if not isinstance(value, Mapping):
            raise self.fail(key, f"must be a table (got {value!r})")
        return _Reader(self.path, value, self._name(key))

    def array(self, key: str) -> list[Any]:
        self.seen.add(key)
        value = self.table.get(key, [])
        if not isinstance(value, list):
            raise self.fail(key, f"must be an array (got {value!r})")
        return value

    def point(self, key: str) -> tuple[float, float]:
        self.seen.add(key)
        value = self.table.get(key)
        if (
            not isinstance(value, list)
            or len(value) != 2
            or not all(isinstance(v, int | float) and not isinstance(v, bool)
                       and math.isfinite(v) and abs(v) <= MAX_MAGNITUDE for v in value)
        ):
            raise self.fail(key, f"must be a point [x, y] in metres (got {value!r})")
        return float(value[0]), float(value[1])

    def reject_unknown(self, allowed: str = "") -> None:
        unknown = sorted(set(self.table) - self.seen)
        if unknown:
            known = allowed or ", ".join(sorted(self.seen))
            raise self.fail(unknown[0], f"unknown key (known here: {known})")


def _obstacle(path: Path, table: Any, where: str) -> Obstacle:
    if not isinstance(table, Mapping):
        raise ScenarioError(path, where, f"must be a table (got {table!r})")
    r = _Reader(path, table, where)
    kind = r.string("type", "")
    name = r.string("name", "")
    if kind == "circle":
        x, y = r.number("x", required=True), r.number("y", required=True)
        obstacle: Obstacle = Circle(x, y, r.number("radius", required=True, positive=True), name)
    elif kind == "wall":
        (x0, y0), (x1, y1) = r.point("from"), r.point("to")
        thickness = r.number("thickness", 0.0)
        if thickness < 0:
            raise r.fail("thickness", f"must be >= 0 (got {thickness})")
        obstacle = Segment(x0, y0, x1, y1, thickness, name)
    elif kind == "polygon":
        raw = r.array("points")
        if len(raw) < 3:
            raise r.fail("points", f"needs at least 3 points [x, y] (got {len(raw)})")
        pts = tuple(_Reader(path, {"p": p}, f"{where}.points[{i}]").point("p")
                    for i, p in enumerate(raw))
        obstacle = Polygon(pts, name)
    else:
        raise r.fail("type", f'must be "circle", "wall" or "polygon" (got {kind!r})')
    r.reject_unknown()
    return obstacle


def _check_driver(path: Path, spec: Mapping[str, Any], chair: Mapping[str, float]) -> None:
    # Build the driver once now so a bad spec fails at load time (exit 2), not mid-run,
    # against the ellipse of this scenario's chair (its v_max/w_max overrides included).
    from hilbench.drivers import DriverSpecError, make_driver
    from hilbench.drivers.base import Limits

    defaults = Limits()
    try:
        limits = Limits(v_max=chair.get("v_max", defaults.v_max),
                        w_max=chair.get("w_max", defaults.w_max))
    except ValueError as exc:
        raise ScenarioError(path, "chair.parameters", str(exc)) from None
    try:
        make_driver(spec, seed=0, limits=limits, where="driver")
    except DriverSpecError as exc:
        raise ScenarioError(path, "", str(exc)) from None


def load_scenario(path: Path | str) -> Scenario:
    """Read and validate one scenario file; raises ScenarioError naming the field."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError(path, "", "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(path, "", f"cannot read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(path, "", f"not valid TOML: {exc}") from None

    top = _Reader(path, raw)
    name = top.string("name", path.stem)
    if (problem := name_problem(name)) is not None:
        raise top.fail("name", f"{problem} (got {name[:40]!r}{'...' if len(name) > 40 else ''})"
                       + ("; set `name` in the file" if "name" not in raw else ""))
    description = top.string("description", "")
    duration = top.number("duration", required=True, positive=True)
    if duration > MAX_DURATION_S:
        raise top.fail("duration", f"must be at most {MAX_DURATION_S:g} s (got {duration:g})")
    top.seen.add("seed")
    seed = raw.get("seed", 0)
    if isinstance(seed, float) and math.isfinite(seed) and seed.is_integer():
        seed = int(seed)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise top.fail("seed", f"must be an integer from 0 to {MAX_SEED} (got {seed!r})")

    c = top.sub("chair")
    params = c.sub("parameters")
    chair = ChairSetup(
        x=c.number("x", 0.0),
        y=c.number("y", 0.0),
        heading=math.radians(c.number("heading_deg", 0.0)),
        length=c.number("length", 1.10, positive=True),
        width=c.number("width", 0.66, positive=True),
        parameters={k: params.number(k, required=True) for k in params.table},
    )
    c.reject_unknown()

    w = top.sub("world")
    obstacles = tuple(
        _obstacle(path, o, f"world.obstacles[{i}]") for i, o in enumerate(w.array("obstacles"))
    )
    w.reject_unknown()

    top.seen.add("driver")
    driver = raw.get("driver")
    if not isinstance(driver, Mapping):
        raise ScenarioError(path, "driver", 'is required: a table such as {model = "keypress"}')
    _check_driver(path, driver, chair.parameters)

    e = top.sub("expect")
    stop = e.sub("stop_clearance")
    g = e.sub("goal") if "goal" in e.table else None
    goal = None
    if g is not None:
        goal = Goal(
            x=g.number("x", required=True),
            y=g.number("y", required=True),
            radius=g.number("radius", 0.5, positive=True),
            within=g.number("within", duration, positive=True),
        )
        g.reject_unknown()
    expect = Expectations(
        collision=e.boolean("collision", False),
        min_clearance=e.number("min_clearance"),
        stop_clearance_min=stop.number("min"),
        stop_clearance_max=stop.number("max"),
        intention_preserved=e.boolean("intention_preserved", True),
        transparency=e.boolean("transparency", True),
        dut_alive=e.boolean("dut_alive", True),
        goal=goal,
    )
    stop.reject_unknown()
    e.reject_unknown()

    faults = top.array("faults")
    for i, f in enumerate(faults):
        if not isinstance(f, Mapping):
            raise ScenarioError(path, f"faults[{i}]", f"must be a table (got {f!r})")
    top.reject_unknown(
        "name, description, duration, seed, chair, world, driver, expect, faults"
    )
    return Scenario(
        name=name, path=path, description=description, duration=duration, chair=chair,
        obstacles=obstacles, driver=driver, expect=expect, seed=seed, faults=tuple(faults),
        raw=raw,
    )


def discover(paths: list[str | Path]) -> list[Path]:
    """Expand files and folders (recursively, *.toml) into scenario files, in order."""
    found: list[Path] = []
    for p in map(Path, paths):
        try:
            p.stat()
        except FileNotFoundError:
            pass
        except (OSError, ValueError) as exc:  # a name too long, a NUL byte, no permission
            raise ScenarioError(p, "", f"cannot be read ({getattr(exc, 'strerror', None) or exc})"
                                ) from None
        if p.is_dir():
            found.extend(sorted(q for q in p.rglob("*.toml") if q.is_file()))
        elif p.exists():
            found.append(p)
        elif (BUILTIN_DIR / p).exists():  # `hilbench run safety` finds the built-in folder
            q = BUILTIN_DIR / p
            found.extend(sorted(q.rglob("*.toml")) if q.is_dir() else [q])
        else:
            raise ScenarioError(p, "", "no such file or folder (see `hilbench list`)")
    return found


def builtin_scenarios() -> list[Path]:
    """Every built-in scenario file."""
    return sorted(BUILTIN_DIR.rglob("*.toml"))
