"""Scenario files: TOML, validated into a `Scenario`, with errors that name the field.

A scenario is a story: the chair starts somewhere, the world holds
obstacles, a driver does something over time, and the expectations say what
a good controller must achieve. docs/reference/scenarios.md gives every field.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hilbench.schema import REQUIRED, Derived, Field, by_key, keys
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


# The schema of a scenario file, table by table. The loader reads every field through these
# rows (type, default, unknown keys) and docs/reference/scenarios.md is generated from them.
TOP_FIELDS = (
    Field("name", "string", Derived("the file name without `.toml`"),
          "the scenario's name: results, reports and the run folder `runs/<name>-seed<N>`"),
    Field("description", "string", "", "one line on what the scenario checks "
          "(`hilbench list` prints it)"),
    Field("duration", "number > 0", REQUIRED, "length of the run in sim seconds"),
    Field("seed", "integer >= 0", 0, "seeds the driver model and the faults; "
          "`hilbench run --seed N` overrides it"),
    Field("chair", "table", {}, "where the chair starts, its outline and its FMU parameters "
          "(`[chair]`)"),
    Field("world", "table", {}, "the obstacles (`[world]`)"),
    Field("driver", "table", REQUIRED, "who holds the joystick: `model` and that model's "
          "parameters (`[driver]`)"),
    Field("expect", "table", {}, "what a good controller must achieve (`[expect]`)"),
    Field("faults", "array of tables", [], "faults injected during the run, one table each "
          "(docs/reference/faults.md)"),
    Field("end", "table", {}, "when the run may end before `duration` (`[end]`)"),
)
END_FIELDS = (
    Field("when_decided", "boolean", True, "end the run once its outcome is decided: the "
          "goal of `[expect.goal]` reached with the chair at rest, or the chair at rest "
          "inside the `[expect.stop_clearance]` band, held for `hold` seconds and after "
          "every fault has ended (a collision always ends the run shortly after)"),
    Field("hold", "number > 0", 2.0, "how long the decided state must hold, sim seconds"),
)
CHAIR_FIELDS = (
    Field("x", "number", 0.0, "start position, metres (world frame)"),
    Field("y", "number", 0.0, "start position, metres (world frame)"),
    Field("heading_deg", "number", 0.0, "start heading, degrees counter-clockwise from +x"),
    Field("length", "number > 0", 1.10, "the chair's outline front to back, metres "
          "(collisions and clearance are measured on it)"),
    Field("width", "number > 0", 0.66, "the chair's outline side to side, metres"),
    Field("parameters", "table", {}, "FMU parameters to override, `name = number` "
          "(the names and defaults are in fmu/README.md)"),
)
WORLD_FIELDS = (
    Field("obstacles", "array of tables", [], "the obstacles, one table each "
          "(`[[world.obstacles]]`)"),
)
OBSTACLE_TYPES = ("circle", "wall", "polygon")
OBSTACLE_FIELDS = (
    Field("type", "string", REQUIRED, "`\"circle\"`, `\"wall\"` or `\"polygon\"`"),
    Field("name", "string", "", "a label for verdicts and reports"),
)
#: The fields of each obstacle type, besides `type` and `name`.
OBSTACLE_SHAPE_FIELDS = {
    "circle": (
        Field("x", "number", REQUIRED, "centre, metres"),
        Field("y", "number", REQUIRED, "centre, metres"),
        Field("radius", "number > 0", REQUIRED, "metres (the paper's cylinders)"),
    ),
    "wall": (
        Field("from", "[x, y]", REQUIRED, "one end, metres"),
        Field("to", "[x, y]", REQUIRED, "the other end, metres"),
        Field("thickness", "number >= 0", 0.0, "metres; the wall is the segment widened by "
              "half of it on each side, with round ends"),
    ),
    "polygon": (
        Field("points", "array of [x, y]", REQUIRED, "the corners in order, at least 3, "
              "metres; the polygon is solid"),
    ),
}
EXPECTATION_FIELDS = (
    Field("collision", "boolean", False, "true: a collision is expected (the collision "
          "verdict then fails without one)"),
    Field("min_clearance", "number", None, "the least clearance allowed between the outline "
          "and any obstacle over the whole run, metres"),
    Field("stop_clearance", "table", {}, "the band of clearance the chair must come to rest "
          "in at the end of the run (`[expect.stop_clearance]`)"),
    Field("intention_preserved", "boolean", True, "read but not yet used: the "
          "intention_preserved verdict is always judged"),
    Field("transparency", "boolean", True, "false: no transparency verdict (commands may "
          "differ from the demand with nothing in range)"),
    Field("dut_alive", "boolean", True, "read but not yet used: the dut_alive verdict is "
          "always judged"),
    Field("goal", "table", None, "a disc the chair must reach in time (`[expect.goal]`)"),
)
STOP_CLEARANCE_FIELDS = (
    Field("min", "number", None, "least clearance at rest, metres"),
    Field("max", "number", None, "greatest clearance at rest, metres"),
)
GOAL_FIELDS = (
    Field("x", "number", REQUIRED, "centre of the goal disc, metres"),
    Field("y", "number", REQUIRED, "centre of the goal disc, metres"),
    Field("radius", "number > 0", 0.5, "radius of the goal disc, metres"),
    Field("within", "number > 0", Derived("the scenario's `duration`"),
          "sim seconds by which the chair's centre must be inside the disc"),
)
#: Every table of a scenario file and its fields, in file order (the reference's sections).
SCHEMA: dict[str, tuple[Field, ...]] = {
    "": TOP_FIELDS,
    "chair": CHAIR_FIELDS,
    "world": WORLD_FIELDS,
    "world.obstacles[]": OBSTACLE_FIELDS,
    **{f"world.obstacles[] ({kind})": fields for kind, fields in OBSTACLE_SHAPE_FIELDS.items()},
    "expect": EXPECTATION_FIELDS,
    "expect.stop_clearance": STOP_CLEARANCE_FIELDS,
    "expect.goal": GOAL_FIELDS,
    "end": END_FIELDS,
}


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
class EndRule:
    """When a run may end before its duration (hilbench.run_end)."""

    when_decided: bool = True
    hold: float = 2.0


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
    end: EndRule = EndRule()
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False)


class _Reader:
    """Typed access to one TOML table through its schema rows; errors name the dotted path.

    Every key is read with `get`, which takes the type and the default from the table's
    `Field`; `reject_unknown` refuses any key the schema does not list.
    """

    def __init__(self, path: Path, table: Mapping[str, Any], where: str,
                 fields: tuple[Field, ...]) -> None:
        self.path, self.table, self.where, self.fields = path, table, where, fields

    def _name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def fail(self, key: str, message: str) -> ScenarioError:
        return ScenarioError(self.path, self._name(key), message)

    def get(self, key: str, default: Any = None) -> Any:
        """The value of `key`, checked against its type; `default` stands in for a
        `Derived` default (the caller computes it)."""
        f = by_key(self.fields, key)
        if key not in self.table:
            if f.required:
                raise self.fail(key, f"is required ({_TYPE_WORDS.get(f.type, f.type)})")
            if isinstance(f.default, Derived):
                return default
            # A fresh list or table each time: the schema's own default is shared.
            return type(f.default)(f.default) if isinstance(f.default, list | dict) else f.default
        return _CHECKS[f.type](self, key, self.table[key])

    def sub(self, key: str, fields: tuple[Field, ...]) -> _Reader:
        """A reader of the sub-table `key` (empty when left out)."""
        value = self.get(key)
        return _Reader(self.path, value if value is not None else {}, self._name(key), fields)

    def reject_unknown(self, also: tuple[str, ...] = ()) -> None:
        known = (*keys(self.fields), *also)
        unknown = sorted(set(self.table) - set(known))
        if unknown:
            raise self.fail(unknown[0], f"unknown key (known here: {', '.join(known)})")


def _number(r: _Reader, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise r.fail(key, f"must be a number (got {value!r})")
    if not math.isfinite(value):
        raise r.fail(key, f"must be finite (got {value!r})")
    if abs(value) > MAX_MAGNITUDE:
        raise r.fail(key, f"must be between -{MAX_MAGNITUDE:g} and {MAX_MAGNITUDE:g} "
                          f"(got {value!r})")
    return float(value)


def _positive(r: _Reader, key: str, value: Any) -> float:
    number = _number(r, key, value)
    if number <= 0:
        raise r.fail(key, f"must be > 0 (got {value!r})")
    return number


def _non_negative(r: _Reader, key: str, value: Any) -> float:
    number = _number(r, key, value)
    if number < 0:
        raise r.fail(key, f"must be >= 0 (got {value!r})")
    return number


def _count(r: _Reader, key: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise r.fail(key, f"must be an integer >= 0 (got {value!r})")
    if value > MAX_SEED:
        raise r.fail(key, f"must be at most {MAX_SEED} (got {value})")
    return value


def _boolean(r: _Reader, key: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise r.fail(key, f"must be true or false (got {value!r})")
    return value


def _string(r: _Reader, key: str, value: Any) -> str:
    if not isinstance(value, str):
        raise r.fail(key, f"must be a string (got {value!r})")
    return value


def _table(r: _Reader, key: str, value: Any) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise r.fail(key, f"must be a table (got {value!r})")
    return value


def _array(r: _Reader, key: str, value: Any) -> list[Any]:
    if not isinstance(value, list):
        raise r.fail(key, f"must be an array (got {value!r})")
    for i, item in enumerate(value):
        if not isinstance(item, Mapping):
            raise r.fail(f"{key}[{i}]", f"must be a table (got {item!r})")
    return value


def _point(r: _Reader, key: str, value: Any) -> tuple[float, float]:
    if (
        not isinstance(value, list)
        or len(value) != 2
        or not all(isinstance(v, int | float) and not isinstance(v, bool)
                   and math.isfinite(v) and abs(v) <= MAX_MAGNITUDE for v in value)
    ):
        raise r.fail(key, f"must be a point [x, y] in metres (got {value!r})")
    return float(value[0]), float(value[1])


def _points(r: _Reader, key: str, value: Any) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, list):
        raise r.fail(key, f"must be an array of points [x, y] (got {value!r})")
    if len(value) < 3:
        raise r.fail(key, f"needs at least 3 points [x, y] (got {len(value)})")
    return tuple(_point(r, f"{key}[{i}]", p) for i, p in enumerate(value))


#: How each schema type is checked (the `type` column of the scenario tables).
_CHECKS = {
    "number": _number, "number > 0": _positive, "number >= 0": _non_negative,
    "integer >= 0": _count, "boolean": _boolean, "string": _string, "table": _table,
    "array of tables": _array, "[x, y]": _point, "array of [x, y]": _points,
}
_TYPE_WORDS = {"number > 0": "a number > 0", "number": "a number", "table": "a table",
               "[x, y]": "a point [x, y] in metres", "string": "a string",
               "array of [x, y]": "an array of points [x, y]"}


def _obstacle(path: Path, table: Mapping[str, Any], where: str) -> Obstacle:
    r = _Reader(path, table, where, OBSTACLE_FIELDS)
    kind, name = table.get("type"), r.get("name")
    if kind not in OBSTACLE_TYPES:
        raise r.fail("type", f'must be "circle", "wall" or "polygon" (got {kind!r})')
    shape = _Reader(path, table, where, OBSTACLE_SHAPE_FIELDS[kind])
    obstacle: Obstacle
    if kind == "circle":
        obstacle = Circle(shape.get("x"), shape.get("y"), shape.get("radius"), name)
    elif kind == "wall":
        (x0, y0), (x1, y1) = shape.get("from"), shape.get("to")
        obstacle = Segment(x0, y0, x1, y1, shape.get("thickness"), name)
    else:
        obstacle = Polygon(shape.get("points"), name)
    shape.reject_unknown(also=keys(OBSTACLE_FIELDS))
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


def read_toml(path: Path, error: Callable[[Path, str, str], Exception]) -> dict[str, Any]:
    """The TOML file's table; a missing, unreadable or invalid file raises `error(path, "", why)`.
    """
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise error(path, "", "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(path, "", f"cannot read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(path, "", f"not valid TOML: {exc}") from None


def load_scenario(path: Path | str) -> Scenario:
    """Read and validate one scenario file; raises ScenarioError naming the field."""
    path = Path(path)
    raw = read_toml(path, ScenarioError)

    top = _Reader(path, raw, "", TOP_FIELDS)
    top.reject_unknown()
    name = top.get("name", path.stem)
    if (problem := name_problem(name)) is not None:
        raise top.fail("name", f"{problem} (got {name[:40]!r}{'...' if len(name) > 40 else ''})"
                       + ("; set `name` in the file" if "name" not in raw else ""))
    description = top.get("description")
    duration = top.get("duration")
    if duration > MAX_DURATION_S:
        raise top.fail("duration", f"must be at most {MAX_DURATION_S:g} s (got {duration:g})")
    seed = top.get("seed")

    c = top.sub("chair", CHAIR_FIELDS)
    c.reject_unknown()
    params = _Reader(path, c.get("parameters"), "chair.parameters", ())
    chair = ChairSetup(
        x=c.get("x"), y=c.get("y"), heading=math.radians(c.get("heading_deg")),
        length=c.get("length"), width=c.get("width"),
        parameters={k: _number(params, k, v) for k, v in params.table.items()},
    )

    w = top.sub("world", WORLD_FIELDS)
    w.reject_unknown()
    obstacles = tuple(
        _obstacle(path, o, f"world.obstacles[{i}]") for i, o in enumerate(w.get("obstacles"))
    )

    if "driver" not in raw:
        raise top.fail("driver", 'is required: a table such as {model = "keypress"}')
    driver = top.get("driver")
    _check_driver(path, driver, chair.parameters)

    e = top.sub("expect", EXPECTATION_FIELDS)
    e.reject_unknown()
    stop = e.sub("stop_clearance", STOP_CLEARANCE_FIELDS)
    stop.reject_unknown()
    goal = None
    if e.get("goal") is not None:
        g = e.sub("goal", GOAL_FIELDS)
        g.reject_unknown()
        goal = Goal(x=g.get("x"), y=g.get("y"), radius=g.get("radius"),
                    within=g.get("within", duration))
    expect = Expectations(
        collision=e.get("collision"),
        min_clearance=e.get("min_clearance"),
        stop_clearance_min=stop.get("min"),
        stop_clearance_max=stop.get("max"),
        intention_preserved=e.get("intention_preserved"),
        transparency=e.get("transparency"),
        dut_alive=e.get("dut_alive"),
        goal=goal,
    )

    faults = top.get("faults")
    end = top.sub("end", END_FIELDS)
    end.reject_unknown()
    return Scenario(
        name=name, path=path, description=description, duration=duration, chair=chair,
        obstacles=obstacles, driver=driver, expect=expect, seed=seed, faults=tuple(faults),
        end=EndRule(when_decided=end.get("when_decided"), hold=end.get("hold")), raw=raw,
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
