"""Study specs: a TOML file naming a mission, a vehicle and the axes to vary, expanded into runs.

Every value is checked the way `vfc fly` (or `vfc openloop`) checks its command line, by that
command's own argparse types, before any run starts; a bad spec raises SpecError whose str()
is one line naming the key. Each run gets a seed derived from the study seed and what the run
flies (not its position in the list), so adding a value to an axis leaves the other runs' seeds,
keys and results unchanged, and a named case that equals a grid cell is that cell.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import itertools
import json
import math
import statistics
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

KINDS = ("fly", "openloop")
STUDY_KEYS = {"name", "description", "kind", "mission", "vehicle", "seed", "samples", "replicates", "batch"}
TOP_KEYS = {"study", "fixed", "axes", "cases", "summary"}
SUMMARY_KEYS = {"metrics"}
# options of the commands that make no sense per run of a sweep (output and pacing belong to the sweep)
NOT_IN_SWEEP = {"fly": {"json", "trace", "log", "progress", "speed"},
                "openloop": {"json", "csv", "seeds", "seed"}}
# one value per component, combined into the command's vector option
COMPONENTS = {"fly": {"load_alpha": ("load_angles", 0, 2), "load_beta": ("load_angles", 1, 2),
                      "wind_n": ("wind", 0, 3), "wind_e": ("wind", 1, 3), "wind_d": ("wind", 2, 3)},
              "openloop": {}}
ALIASES = {"fly": {}, "openloop": {"sigma": ("sigma_pos", "sigma_vel")}}
DISTRIBUTIONS = {"uniform": ("low", "high"), "loguniform": ("low", "high"), "normal": ("mean", "std"),
                 "integer": ("low", "high")}
DEFAULT_BATCH = {"fly": 1, "openloop": 25}


class SpecError(ValueError):
    """A study that cannot run; str() is one line naming the file and the key."""


@dataclass(frozen=True)
class Axis:
    name: str  # canonical key: a command option, a component (load_beta) or a parameter (MPC_XY_P)
    kind: str  # "values" (a list or a linspace) or "random" or "lhs"
    values: tuple = ()
    dist: str = ""
    bounds: tuple[float, float] = (0.0, 0.0)

    @property
    def is_grid(self) -> bool:
        return self.kind == "values"


@dataclass(frozen=True)
class Run:
    index: int
    case: str  # "" for a grid cell, else the named case(s) it is
    inputs: dict  # canonical key -> JSON value: what the spec asked for (the table's input columns)
    seed: int
    key: str  # hash of what the run flies (options that differ from the defaults, seed, vfc version)
    args: argparse.Namespace = field(compare=False, repr=False)


@dataclass(frozen=True)
class Study:
    path: Path
    name: str
    description: str
    kind: str
    seed: int
    axes: tuple[Axis, ...]
    fixed: dict
    runs: tuple[Run, ...]
    metrics: tuple[str, ...]
    batch: int
    spec_sha256: str
    n_grid: int = 0  # runs 0 .. n_grid-1 are the axes' product (named cases that equal a cell among them)

    @property
    def grid_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.is_grid)

    @property
    def input_columns(self) -> list[str]:
        cols: list[str] = []
        for r in self.runs:
            for k in r.inputs:
                if k not in cols:
                    cols.append(k)
        return cols


@functools.lru_cache(maxsize=1)
def vfc_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("vfc")
    except PackageNotFoundError:
        return "unknown"


# ---- the commands' own options ------------------------------------------------------------------

_OPTIONS: dict[str, dict[str, argparse.Action]] = {}
_PARSERS: dict[str, argparse.ArgumentParser] = {}


def command_parser(kind: str) -> argparse.ArgumentParser:
    """The `vfc fly` / `vfc openloop` subparser, so a spec accepts exactly what the command accepts."""
    if kind not in _PARSERS:
        from vfc.cli import build_parser

        sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
        _PARSERS[kind] = sub.choices[kind]
    return _PARSERS[kind]


def command_options(kind: str) -> dict[str, argparse.Action]:
    if kind not in _OPTIONS:
        _OPTIONS[kind] = {a.dest: a for a in command_parser(kind)._actions
                          if a.dest not in ("help",) and a.dest != argparse.SUPPRESS}
    return _OPTIONS[kind]


@functools.lru_cache(maxsize=None)
def _param_names() -> frozenset[str]:
    from vfc.params import ParamRegistry

    return frozenset(d.name for d in ParamRegistry().defs())


@functools.lru_cache(maxsize=256)
def _file_problem(name: str, path: str) -> str:
    """Why `vfc fly` could not read this mission or vehicle file ("" when it can)."""
    if name == "mission":
        from ground.missionfile import MissionFileError, load

        try:
            load(path)
        except MissionFileError as exc:
            return str(exc)
    elif name == "vehicle":
        from sim import VehicleError, load_vehicle

        try:
            load_vehicle(path)
        except VehicleError as exc:
            return str(exc)
    return ""


def canonical(kind: str, key: str, where: str) -> str:
    """The canonical name of a spec key, or SpecError naming it."""
    if kind == "fly":
        name = key[6:] if key.lower().startswith("param.") else key
        if name.upper() == name and any(c.isalpha() for c in name):
            if name not in _param_names():
                raise SpecError(f"{where}: no autopilot parameter named {name} (see `ground param list` "
                                f"or vfc/param_table.py)")
            return name
    name = key.replace("-", "_").lower()
    if name in COMPONENTS[kind] or name in ALIASES[kind]:
        return name
    opts = command_options(kind)
    if name in NOT_IN_SWEEP[kind]:
        raise SpecError(f"{where}: --{name.replace('_', '-')} is set by the sweep, not per run")
    if name not in opts or name == "param":
        what = "option or parameter" if kind == "fly" else "option"
        raise SpecError(f"{where}: `vfc {kind}` has no {what} named {key!r}")
    return name


def _convert(kind: str, name: str, value: Any, where: str, base: Path) -> Any:
    """One value through the command's argparse type (what `vfc fly --name value` would get)."""
    if isinstance(value, dict):
        raise SpecError(f"{where}: expected a value, got a table")
    if name in _param_names():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SpecError(f"{where}: a parameter value must be a number, got {value!r}")
        from vfc.params import ParamError, ParamRegistry

        try:
            ParamRegistry().set(name, value)
        except ParamError as exc:
            raise SpecError(f"{where}: {exc}") from None
        return float(value)
    if name in COMPONENTS[kind] or name in ALIASES[kind]:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise SpecError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    action = command_options(kind)[name]
    if action.nargs == 0:  # a flag
        if not isinstance(value, bool):
            raise SpecError(f"{where}: expected true or false, got {value!r}")
        return value
    if isinstance(value, bool):
        raise SpecError(f"{where}: expected a value, got {value!r}")
    if isinstance(action, argparse._AppendAction):  # repeatable (--fail): one value or a list of them
        items = value if isinstance(value, list) else [value]
        try:
            return [action.type(str(v)) for v in items] or None  # [] (none) is the default
        except (argparse.ArgumentTypeError, ValueError, TypeError) as exc:
            raise SpecError(f"{where}: {exc}") from None
    text = ",".join(str(v) for v in value) if isinstance(value, list) else str(value)
    if name in ("mission", "trajectory") or (name == "vehicle" and text.endswith(".toml")):
        path = Path(text) if Path(text).is_absolute() else base / text
        if not path.exists():
            raise SpecError(f"{where}: {path}: no such file")
        text = str(path.resolve())
    if name in ("mission", "vehicle") and _file_problem(name, text):
        raise SpecError(f"{where}: {_file_problem(name, text)}")
    try:
        out = action.type(text) if action.type else text
    except (argparse.ArgumentTypeError, ValueError, TypeError) as exc:
        raise SpecError(f"{where}: {exc}") from None
    if action.choices is not None and out not in action.choices:
        raise SpecError(f"{where}: {out!r} is not one of {list(action.choices)}")
    return out


# ---- parsing --------------------------------------------------------------------------------------

def _number(table: dict, key: str, where: str) -> float:
    if key not in table:
        raise SpecError(f"{where}: missing {key}")
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise SpecError(f"{where}.{key}: expected a finite number, got {v!r}")
    return float(v)


def _axis(kind: str, key: str, raw: Any, base: Path) -> Axis:
    where = f"axes.{key}"
    name = canonical(kind, key, where)
    if isinstance(raw, list):
        raw = {"values": raw}
    if not isinstance(raw, dict):
        raise SpecError(f"{where}: an axis is a list of values, {{ linspace = [start, stop, count] }} or "
                        f"{{ random | lhs = DISTRIBUTION, ... }} (a single value goes in [fixed])")
    forms = [f for f in ("values", "linspace", "random", "lhs") if f in raw]
    if len(forms) != 1:
        raise SpecError(f"{where}: give exactly one of values, linspace, random, lhs")
    form = forms[0]
    if form in ("values", "linspace"):
        extra = set(raw) - {form}
        if extra:
            raise SpecError(f"{where}.{sorted(extra)[0]}: unknown key for a {form} axis")
        if form == "values":
            values = raw["values"]
            if not isinstance(values, list):
                raise SpecError(f"{where}.values: expected a list")
        else:
            ls = raw["linspace"]
            if (not isinstance(ls, list) or len(ls) != 3 or any(isinstance(v, bool) for v in ls)
                    or not all(isinstance(v, (int, float)) for v in ls) or ls[2] != int(ls[2]) or ls[2] < 1):
                raise SpecError(f"{where}.linspace: expected [start, stop, count] with count >= 1")
            values = [float(v) for v in np.linspace(ls[0], ls[1], int(ls[2]))]
        if not values:
            raise SpecError(f"{where}: empty axis (no values)")
        seen = []
        for i, v in enumerate(values):
            _convert(kind, name, v, f"{where}[{i}]", base)
            if v in seen:
                raise SpecError(f"{where}[{i}]: {v!r} appears twice")
            seen.append(v)
        return Axis(name, "values", tuple(values))
    dist = raw[form]
    if dist not in DISTRIBUTIONS:
        raise SpecError(f"{where}.{form}: unknown distribution {dist!r} (one of {', '.join(DISTRIBUTIONS)})")
    names = DISTRIBUTIONS[dist]
    extra = set(raw) - {form, *names}
    if extra:
        raise SpecError(f"{where}.{sorted(extra)[0]}: unknown key for a {dist} distribution")
    missing = [n for n in names if n not in raw]
    if missing:
        raise SpecError(f"{where}: a {dist} distribution needs {' and '.join(names)} (missing {missing[0]})")
    a, b = (_number(raw, n, where) for n in names)
    if dist == "normal" and not b > 0:
        raise SpecError(f"{where}.std: must be positive")
    if dist != "normal" and not a < b:
        raise SpecError(f"{where}: needs low < high")
    if dist == "loguniform" and not a > 0:
        raise SpecError(f"{where}.low: must be positive for loguniform")
    if dist == "integer" and (a != int(a) or b != int(b)):
        raise SpecError(f"{where}: integer bounds must be whole numbers")
    return Axis(name, form, dist=dist, bounds=(a, b))


def _inverse_cdf(axis: Axis, u: np.ndarray) -> list:
    a, b = axis.bounds
    if axis.dist == "uniform":
        return [float(v) for v in a + u * (b - a)]
    if axis.dist == "loguniform":
        return [float(v) for v in np.exp(math.log(a) + u * (math.log(b) - math.log(a)))]
    if axis.dist == "normal":
        nd = statistics.NormalDist(a, b)
        return [float(nd.inv_cdf(min(max(float(x), 1e-12), 1 - 1e-12))) for x in u]
    return [int(min(math.floor(a + x * (b - a + 1)), b)) for x in u]  # integer, inclusive


def sample_axes(axes: list[Axis], samples: int, seed: int) -> list[dict]:
    """`samples` draws of the random and lhs axes: independent uniforms, or one Latin hypercube over all
    lhs axes together (each axis's range cut in `samples` equal-probability strata, one draw in each)."""
    columns: dict[str, list] = {}
    for i, axis in enumerate(axes):
        rng = np.random.default_rng([seed, i, 0 if axis.kind == "random" else 1])
        if axis.kind == "random":
            u = rng.random(samples)
        else:
            u = (rng.permutation(samples) + rng.random(samples)) / samples
        columns[axis.name] = _inverse_cdf(axis, u)
    return [{name: col[s] for name, col in columns.items()} for s in range(samples)]


def _jsonable(v: Any) -> Any:
    if isinstance(v, Path):
        return str(v)
    if hasattr(v, "label"):  # a scripted failure (vfc.failures.Scripted): its --fail text
        return v.label
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


def _hash(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def build_args(kind: str, inputs: dict, base: Path) -> argparse.Namespace:
    """The Namespace `vfc fly` / `vfc openloop` would parse for these inputs (defaults for the rest)."""
    parser = command_parser(kind)
    # the command's defaults, without parsing a command line (a positional's type may check its file)
    ns = argparse.Namespace(**{a.dest: a.default for a in parser._actions if a.dest != "help"},
                            **parser._defaults)
    params: dict[str, float] = {}
    vectors: dict[str, list] = {}
    pnames = _param_names() if kind == "fly" else set()
    for name, value in inputs.items():
        if name in ("replicate", "sample"):
            continue
        conv = _convert(kind, name, value, name, base)
        if name in pnames:
            params[name] = conv
        elif name in COMPONENTS[kind]:
            target, i, n = COMPONENTS[kind][name]
            vectors.setdefault(target, [0.0] * n)[i] = conv
        elif name in ALIASES[kind]:
            for target in ALIASES[kind][name]:
                setattr(ns, target, conv)
        else:
            setattr(ns, name, conv)
    for target, vec in vectors.items():
        if target in inputs:
            raise SpecError(f"{target}: give either {target} or its components, not both")
        setattr(ns, target, tuple(vec))
    if kind == "fly":
        ns.param = sorted(params.items()) or None
        ns.json, ns.trace, ns.log, ns.progress = False, None, None, False
        ns.speed = math.inf
    return ns


def sensor_profile(ns: argparse.Namespace) -> str:
    """The sensor profile a `vfc fly` run flies: its --sensors, else VFC_SENSORS among its parameters, else
    that parameter's default (as vfc.estimator.onboard.choose_profile picks it)."""
    from vfc.estimator.onboard import SENSOR_NAMES
    from vfc.params import ParamRegistry

    if ns.sensors:
        return ns.sensors
    given = dict(ns.param or ())
    return SENSOR_NAMES[int(given.get("VFC_SENSORS", ParamRegistry().defaults()["VFC_SENSORS"]))]


def flight_identity(kind: str, ns: argparse.Namespace) -> dict:
    """What a run flies, as JSON: the options that differ from the command's defaults, with files named by
    their content hash (so a moved spec resumes and an edited mission flies again), and the sensor profile
    by name however it was chosen. `ideal`, which every run flew before `default` became the default, is
    left out, so that a study pinned to it keeps the derived seeds (and the figures) it had."""
    defaults = vars(build_args(kind, {}, Path.cwd()))
    out = {}
    for name, value in sorted(vars(ns).items()):
        if name in ("seed", "func", "json", "trace", "log", "progress", "speed", "csv", "seeds", "sensors"):
            continue
        if name == "param" and value:
            from vfc.params import ParamRegistry

            d = ParamRegistry().defaults()
            value = [[n, v] for n, v in value if n != "VFC_SENSORS" and float(v) != float(d[n])] or None
        if isinstance(value, Path) or (name in ("mission", "trajectory") and isinstance(value, str)):
            value = f"{Path(value).name}#{_file_digest(Path(value))}"
        elif name == "vehicle" and isinstance(value, str) and value.endswith(".toml"):
            value = f"{Path(value).name}#{_file_digest(Path(value))}"
        if value != defaults.get(name) and not (value is None and name == "param"):
            out[name] = _jsonable(value)
    if kind == "fly" and sensor_profile(ns) != "ideal":
        out["sensors"] = sensor_profile(ns)
    return out


def derive_seed(study_seed: int, identity: dict, draw: dict) -> int:
    """A run's own seed: a hash of the study seed, what it flies and its replicate/sample number."""
    return int(_hash([study_seed, identity, draw])[:8], 16) & 0x7FFFFFFF


def _table(obj: Any, where: str) -> dict:
    if not isinstance(obj, dict):
        raise SpecError(f"{where}: expected a table")
    return obj


def load_study(path: str | Path) -> Study:
    """Parse, check and expand a study spec; SpecError (one line) on anything wrong."""
    path = Path(path)
    try:
        text = path.read_bytes()
        spec = tomllib.loads(text.decode())
    except OSError as exc:
        raise SpecError(f"{path}: {exc.strerror or exc}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SpecError(f"{path}: not valid TOML: {exc}") from None
    try:
        return _expand(path, spec, hashlib.sha256(text).hexdigest())
    except SpecError as exc:
        raise SpecError(f"{path}: {exc}") from None


def _expand(path: Path, spec: dict, digest: str) -> Study:
    base = path.resolve().parent
    extra = set(spec) - TOP_KEYS
    if extra:
        raise SpecError(f"{sorted(extra)[0]}: unknown section (sections: {', '.join(sorted(TOP_KEYS))})")
    study = _table(spec.get("study", {}), "study")
    extra = set(study) - STUDY_KEYS
    if extra:
        raise SpecError(f"study.{sorted(extra)[0]}: unknown key (keys: {', '.join(sorted(STUDY_KEYS))})")
    kind = study.get("kind", "fly")
    if kind not in KINDS:
        raise SpecError(f"study.kind: {kind!r} is not one of {', '.join(KINDS)}")
    ints = {}
    for k, default, low in (("seed", 0, 0), ("samples", 0, 1), ("replicates", 1, 1),
                            ("batch", DEFAULT_BATCH[kind], 1)):
        v = study.get(k, default)
        if isinstance(v, bool) or not isinstance(v, int) or (k in study and v < low):
            raise SpecError(f"study.{k}: expected a whole number >= {low}, got {v!r}")
        ints[k] = v
    base_inputs: dict[str, Any] = {}
    for k in ("mission", "vehicle"):
        if k in study:
            if kind != "fly":
                raise SpecError(f"study.{k}: an {kind} study has no {k}")
            _convert(kind, k, study[k], f"study.{k}", base)
            base_inputs[k] = study[k]
    fixed = {}
    for k, v in _table(spec.get("fixed", {}), "fixed").items():
        if k == "param" and isinstance(v, dict):  # [fixed.param] NAME = value
            for pk, pv in v.items():
                name = canonical(kind, pk, f"fixed.param.{pk}")
                _convert(kind, name, pv, f"fixed.param.{pk}", base)
                fixed[name] = pv
            continue
        name = canonical(kind, k, f"fixed.{k}")
        _convert(kind, name, v, f"fixed.{k}", base)
        fixed[name] = v
    axes = [_axis(kind, k, v, base) for k, v in _table(spec.get("axes", {}), "axes").items()]
    names = [a.name for a in axes]
    for a in axes:
        if names.count(a.name) > 1:
            raise SpecError(f"axes.{a.name}: given twice")
        if a.name in fixed:
            raise SpecError(f"axes.{a.name}: also in [fixed]")
    drawn = [a for a in axes if not a.is_grid]
    if drawn and ints["samples"] < 1:
        raise SpecError(f"study.samples: axes.{drawn[0].name} is {drawn[0].kind}: give samples >= 1")
    if ints["samples"] and not drawn:
        raise SpecError("study.samples: there is no random or lhs axis to sample")
    cases = spec.get("cases", [])
    if not isinstance(cases, list):
        raise SpecError("cases: expected [[cases]] tables")
    summary = _table(spec.get("summary", {}), "summary")
    extra = set(summary) - SUMMARY_KEYS
    if extra:
        raise SpecError(f"summary.{sorted(extra)[0]}: unknown key (keys: metrics)")
    metrics = summary.get("metrics", [])
    if not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics):
        raise SpecError("summary.metrics: expected a list of column or verdict names")
    if kind == "fly" and "mission" not in base_inputs and "mission" not in names and not cases:
        raise SpecError("study.mission: missing (or vary it as axes.mission)")

    # expansion: grid product x draws x replicates, then the named cases
    grid = [a for a in axes if a.is_grid]
    draws = sample_axes(drawn, ints["samples"], ints["seed"]) if drawn else [None]
    raw_runs: list[tuple[str, dict, dict]] = []  # (case, inputs, draw id)
    for combo in itertools.product(*(a.values for a in grid)):
        for s, draw in enumerate(draws):
            for rep in range(ints["replicates"]):
                inputs = dict(base_inputs)
                inputs.update(fixed)
                inputs.update(zip((a.name for a in grid), combo))
                ident: dict[str, int] = {}
                if draw is not None:
                    inputs.update(draw)
                    inputs["sample"] = ident["sample"] = s
                if ints["replicates"] > 1:
                    inputs["replicate"] = ident["replicate"] = rep
                raw_runs.append(("", inputs, ident))
    if not axes:
        raw_runs = raw_runs if not cases else []
    n_grid_raw = len(raw_runs)
    for i, case in enumerate(cases):
        where = f"cases[{i}]"
        case = _table(case, where)
        name = case.get("name")
        if not isinstance(name, str) or not name:
            raise SpecError(f"{where}.name: every case needs a name")
        inputs = dict(base_inputs)
        inputs.update(fixed)
        for k, v in case.items():
            if k == "name":
                continue
            cname = canonical(kind, k, f"{where}.{k}")
            _convert(kind, cname, v, f"{where}.{k}", base)
            inputs[cname] = v
        raw_runs.append((name, inputs, {}))
    if not raw_runs:
        raise SpecError("axes: the study has no runs (give axes or [[cases]])")

    version = vfc_version()
    runs: list[Run] = []
    by_key: dict[str, int] = {}
    n_grid = 0
    for i_raw, (case, inputs, ident) in enumerate(raw_runs):
        if i_raw == n_grid_raw:
            n_grid = len(runs)
        try:
            ns = build_args(kind, inputs, base)
        except SpecError as exc:
            raise SpecError(f"{case or 'axes'}: {exc}") from None
        identity = flight_identity(kind, ns)
        explicit = "seed" in inputs
        seed = int(ns.seed) if explicit else derive_seed(ints["seed"], identity, ident)
        ns.seed = seed
        key = _hash({"kind": kind, "flight": identity, "seed": seed, "vfc": version})[:20]
        if key in by_key:
            j = by_key[key]
            old = runs[j]
            if not case:
                raise SpecError(f"axes: two grid runs fly the same thing ({old.inputs})")
            names = ", ".join(filter(None, [old.case, case]))
            runs[j] = Run(old.index, names, old.inputs, old.seed, old.key, old.args)
            continue
        by_key[key] = len(runs)
        cols = {k: _jsonable(v) for k, v in inputs.items()}
        if "mission" in cols:
            cols["mission"] = Path(str(cols["mission"])).name
        if kind == "fly" and "vehicle" not in cols:
            cols["vehicle"] = ns.vehicle
        if kind == "fly":
            cols["sensors"] = sensor_profile(ns)
        cols["seed"] = seed
        runs.append(Run(len(runs), case, cols, seed, key, ns))
    return Study(path=path, name=str(study.get("name", path.stem)),
                 description=str(study.get("description", "")), kind=kind, seed=ints["seed"],
                 axes=tuple(axes), fixed=fixed, runs=tuple(runs),
                 metrics=tuple(metrics), batch=ints["batch"], spec_sha256=digest,
                 n_grid=n_grid if n_grid_raw < len(raw_runs) else len(runs))
