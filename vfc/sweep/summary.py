"""summary.md and the figures of a finished study: pass rates and metrics per axis, histograms,
heat maps of two grid axes, worst cases, slowest runs, and for an open-loop study the Monte Carlo
statistics of the error against w_pos + w_vel t."""

from __future__ import annotations

import math
import textwrap
from collections import defaultdict
from pathlib import Path

import numpy as np

from .run import slug
from .table import is_number

MAX_PIVOT = 400  # cells; larger grids get figures only
WORST = 10
SLOWEST = 5
_GENERIC = {"energy_left_j", "energy_used_j", "sim_time_s", "all_pass", "crashed", "status", "error",
            "failed", "vfc_version", "case"}
TRIVIAL = {"index", "seed", "sample", "replicate", "n_verdicts", "n_failed", "wall_time_s", "fly_wall_s", "cpu_time_s"}


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "pass" if v else "FAIL"
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        return f"{v:.4g}"
    return str(v)


def _md_table(head: list[str], rows: list[list]) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(_fmt(c) for c in r) + " |" for r in rows]
    return out


def metric_columns(study, rows: list[dict]) -> list[str]:
    """The spec's [summary] metrics (verdict names or columns), else every numeric verdict value."""
    present = {k for r in rows for k in r}
    if study.metrics:
        return [m if m in present else slug(m) for m in study.metrics if m in present or slug(m) in present]
    inputs = set(study.input_columns)
    out = []
    for k in dict.fromkeys(k for r in rows for k in r):
        if k in inputs or k in TRIVIAL or k.endswith("_pass") or k in ("key", "sim_time_s", "energy_left_j"):
            continue
        vals = [r.get(k) for r in rows if is_number(r.get(k))]
        if vals and not set(vals) <= {0, 1, 0.0, 1.0} and (f"{k}_pass" in present or k not in _GENERIC):
            out.append(k)
    return out[:8]


def _passed(r: dict) -> bool:
    return r.get("status") == "ok" and bool(r.get("all_pass", True))


def _mean(values) -> float:
    v = [x for x in values if is_number(x)]
    return float(np.mean(v)) if v else math.nan


def grid_rows(study, rows: list[dict]) -> list[dict]:
    """The rows of the axes' product (named cases outside the grid are reported on their own)."""
    return [r for r in rows if r["index"] < study.n_grid]


def per_axis(study, rows: list[dict], metrics: list[str]) -> dict[str, list[list]]:
    """For each axis: [value, runs, pass rate, mean of each metric] per value (10 bins for drawn axes)."""
    rows = grid_rows(study, rows)
    out = {}
    for axis in study.axes:
        groups: dict = defaultdict(list)
        if axis.is_grid:
            for r in rows:
                groups[r.get(axis.name)].append(r)
            keys = [v for v in axis.values if v in groups]
        else:
            vals = [r.get(axis.name) for r in rows if is_number(r.get(axis.name))]
            if not vals:
                continue
            edges = np.linspace(min(vals), max(vals), 11)
            for r in rows:
                v = r.get(axis.name)
                if is_number(v):
                    i = min(int(np.searchsorted(edges, v, side="right")) - 1, 9)
                    groups[(float(edges[i]) + float(edges[i + 1])) / 2].append(r)
            keys = sorted(groups)
        out[axis.name] = [[k, len(groups[k]), sum(map(_passed, groups[k])) / len(groups[k])]
                          + [_mean(r.get(m) for r in groups[k]) for m in metrics] for k in keys]
    return out


def pivots(study, rows: list[dict], metric: str) -> list[tuple[str, list[str], list[list]]]:
    """Tables of a metric over the first two grid axes, one per combination of the other grid axes."""
    grid = [a for a in study.grid_axes]
    if len(grid) < 2:
        return []
    a, b, rest = grid[0], grid[1], grid[2:]
    if len(a.values) * len(b.values) * math.prod(len(x.values) for x in rest) > MAX_PIVOT:
        return []
    import itertools

    rows = grid_rows(study, rows)
    out = []
    for combo in itertools.product(*(x.values for x in rest)):
        title = ", ".join(f"{x.name} = {v}" for x, v in zip(rest, combo))
        cells: dict = defaultdict(list)
        for r in rows:
            if all(r.get(x.name) == v for x, v in zip(rest, combo)) and r.get("sample") in (None, 0):
                cells[(r.get(a.name), r.get(b.name))].append(r.get(metric))
        table = [[va] + [_mean(cells.get((va, vb), [])) for vb in b.values] for va in a.values]
        out.append((title, [f"{a.name} \\ {b.name}"] + [str(v) for v in b.values], table))
    return out


def openloop_stats(rows: list[dict]) -> list[dict]:
    """Seed 002 3(f) over the draws of each (sigma_pos, sigma_vel): the mean |e(t)| with its Monte Carlo
    standard error against E|w_pos + w_vel t| = 2 sqrt(2/pi) sqrt(sigma_pos^2 + sigma_vel^2 t^2) (w ~ N(0,
    sigma^2 I3), so w_pos + w_vel t is Gaussian and its norm Maxwell-distributed), and the worst per-draw gap
    between |e(t)| and |w_pos + w_vel t|."""
    groups: dict = defaultdict(list)
    for r in rows:
        if r.get("status") == "ok":
            groups[(r["sigma_pos"], r["sigma_vel"])].append(r)
    out = []
    for (sp, sv), rs in sorted(groups.items()):
        times = sorted(float(k[2:-1]) for k in rs[0] if k.startswith("e_") and k.endswith("s"))
        for t in times:
            e = np.array([r[f"e_{t:g}s"] for r in rs])
            mean, se = float(e.mean()), float(e.std(ddof=1) / math.sqrt(len(e))) if len(e) > 1 else math.nan
            expected = 2.0 * math.sqrt(2.0 / math.pi) * math.sqrt(sp * sp + sv * sv * t * t)
            analytic = float(np.mean([r[f"analytic_{t:g}s"] for r in rs]))
            out.append({"sigma_pos": sp, "sigma_vel": sv, "t": t, "n": len(e), "mean_e": mean, "se": se,
                        "mean_analytic": analytic, "z_draws": (mean - analytic) / se if se > 0 else math.nan,
                        "expected": expected, "z": (mean - expected) / se if se > 0 else math.nan,
                        "residual_max": float(max(r["residual_max"] for r in rs))})
    return out


def _figures(out: Path, study, rows: list[dict], metrics: list[str], axis_tables: dict) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figdir = out / "figures"
    figdir.mkdir(exist_ok=True)
    made = []

    grid = grid_rows(study, rows)

    def save(fig, name: str) -> None:
        fig.tight_layout()
        fig.savefig(figdir / name, dpi=80)
        plt.close(fig)
        made.append(name)
    for axis in study.axes:
        table = axis_tables.get(axis.name)
        if not table:
            continue
        n = 1 + len(metrics)
        fig, axs = plt.subplots(n, 1, figsize=(6, 2.2 * n), sharex=True, squeeze=False)
        xs = [r[0] for r in table]
        numeric = all(is_number(x) for x in xs)
        pos = xs if numeric else list(range(len(xs)))
        axs[0][0].plot(pos, [100 * r[2] for r in table], "o-")
        axs[0][0].set_ylabel("pass rate, %")
        axs[0][0].set_ylim(-5, 105)
        for i, m in enumerate(metrics, 1):
            pts = [(r.get(axis.name), r.get(m)) for r in grid if is_number(r.get(m))]
            if numeric:
                axs[i][0].plot([p[0] for p in pts], [p[1] for p in pts], ".", alpha=0.4)
            axs[i][0].plot(pos, [r[2 + i] for r in table], "o-")
            axs[i][0].set_ylabel("\n".join(textwrap.wrap(m, 24)), fontsize=6)
        if not numeric:
            axs[-1][0].set_xticks(pos, [str(x) for x in xs], rotation=30, fontsize=7)
        axs[-1][0].set_xlabel(axis.name)
        fig.suptitle(f"{study.name}: against {axis.name}", fontsize=9)
        save(fig, f"axis_{slug(axis.name)}.png")
    for m in metrics:
        vals = [r.get(m) for r in rows if is_number(r.get(m))]
        if not vals:
            continue
        fig, ax = plt.subplots(figsize=(5, 3))
        ax.hist(vals, bins=min(40, max(5, len(vals) // 5)))
        ax.set_xlabel(m)
        ax.set_ylabel("runs")
        save(fig, f"hist_{slug(m)}.png")
    for m in metrics:
        for k, (title, head, table) in enumerate(pivots(study, rows, m)):
            data = np.array([[c if is_number(c) else np.nan for c in r[1:]] for r in table], float)
            fig, ax = plt.subplots(figsize=(1.0 + 0.8 * data.shape[1], 1.0 + 0.5 * data.shape[0]))
            im = ax.imshow(data, aspect="auto", origin="lower", cmap="viridis")
            ax.set_xticks(range(len(head) - 1), head[1:], fontsize=7)
            ax.set_yticks(range(len(table)), [str(r[0]) for r in table], fontsize=7)
            a, b = head[0].split(" \\ ")
            ax.set_xlabel(b)
            ax.set_ylabel(a)
            ax.set_title("\n".join(textwrap.wrap(m, 48) + ([title] if title else [])), fontsize=8)
            fig.colorbar(im, ax=ax)
            save(fig, f"heatmap_{slug(m)}_{k}.png")
    return made


def _section(title: str, head: list[str], body: list[list], note: str = "") -> list[str]:
    return [title, ""] + ([note, ""] if note else []) + _md_table(head, body) + [""]


def _header(study, rows: list[dict], stats: dict) -> list[str]:
    errors = sum(r.get("status") != "ok" for r in rows)
    sim = sum(r["sim_time_s"] for r in rows if is_number(r.get("sim_time_s")))
    speed = (f" ({stats['flown_now'] / stats['wall_s']:.2f} flights/s)"
             if stats["flown_now"] and stats["wall_s"] > 0 else "")
    lines = [f"# Study {study.name}", ""] + ([study.description, ""] if study.description else [])
    return lines + [
        f"- spec `{study.path}` (sha256 {study.spec_sha256[:12]}), kind `{study.kind}`, "
        f"study seed {study.seed}",
        f"- {len(rows)} of {stats['runs']} runs in the table; {stats['flown_now']} flown now on "
        f"{stats['engine']} in {stats['wall_s']:.1f} s{speed}",
        f"- {sum(map(_passed, rows))} of {len(rows)} runs passed every verdict; {errors} raised or lost "
        f"their worker; {sim:.0f} s simulated in all", ""]


def _verdicts(rows: list[dict]) -> list[str]:
    cols = [k for k in dict.fromkeys(k for r in rows for k in r) if k.endswith("_pass") and k != "all_pass"]
    body = []
    for c in cols:
        judged = [r for r in rows if c in r]
        ok = sum(bool(r[c]) for r in judged)
        body.append([c[:-5], ok, len(judged), f"{100 * ok / max(1, len(judged)):.1f} %"])
    return _section("## Pass rate per verdict", ["verdict", "passed", "runs", "rate"], body) if cols else []


def _openloop(rows: list[dict]) -> list[str]:
    note = ("mean |e(t)| over the draws and its Monte Carlo standard error (SE); against the mean of "
            "|w_pos + w_vel t| over the same draws (z_draws = difference / SE), and against its expectation "
            "E|w_pos + w_vel t| = 2 sqrt(2/pi) sqrt(sigma_pos^2 + sigma_vel^2 t^2) for w ~ N(0, sigma^2 I) "
            "(z = difference / SE: |z| < 1 about 68 % of the time, < 3 99.7 %); "
            "residual = worst per-draw | |e(t)| - |w_pos + w_vel t| | over the whole run.")
    head = ["sigma_pos, m", "sigma_vel, m/s", "t, s", "draws", "mean |e|, m", "SE, m",
            "mean |w_pos + w_vel t|, m", "z_draws", "expected, m", "z", "residual, m"]
    body = [[s["sigma_pos"], s["sigma_vel"], s["t"], s["n"], s["mean_e"], s["se"], s["mean_analytic"],
             f"{s['z_draws']:+.1e}", s["expected"], f"{s['z']:+.2f}", f"{s['residual_max']:.1e}"]
            for s in openloop_stats(rows)]
    return _section("## Error growth against w_pos + w_vel t (seed 002 3(f))", head, body, note)


def _worst(study, rows: list[dict], metrics: list[str]) -> list[str]:
    bad = [r for r in rows if not _passed(r)]
    bad.sort(key=lambda r: (r.get("status") == "ok", -(r.get("n_failed") or 0), r["index"]))
    cols = [c for c in study.input_columns if c != "vehicle"]
    lines = _section("## Worst cases", ["index"] + cols + ["failed verdicts / error"],
                     [[r["index"]] + [r.get(c) for c in cols] + [r.get("error") or r.get("failed")]
                      for r in bad[:WORST]],
                     f"runs that raised first, then those with the most failed verdicts "
                     f"(first {min(WORST, len(bad))} of {len(bad)})") if bad else []
    shown = [c for c in study.input_columns if c not in ("vehicle", "seed", "mission")]
    for m in metrics if study.metrics else []:
        vals = [r for r in rows if is_number(r.get(m))]
        if vals:
            w = max(vals, key=lambda r: r[m])
            where = ", ".join(f"{c} = {_fmt(w.get(c))}" for c in shown)
            lines.append(f"- largest {m}: {_fmt(w[m])} (run {w['index']}{': ' + where if where else ''})")
    return lines + ([""] if study.metrics else [])


def _slowest(study, rows: list[dict]) -> list[str]:
    timed = sorted((r for r in rows if is_number(r.get("wall_time_s"))), key=lambda r: -r["wall_time_s"])
    cols = [c for c in study.input_columns if c != "vehicle"]
    return _section("## Slowest runs", ["index", "wall time, s", "sim time, s"] + cols,
                    [[r["index"], r["wall_time_s"], r.get("sim_time_s")] + [r.get(c) for c in cols]
                     for r in timed[:SLOWEST]]) if timed else []


def write_summary(out: Path, study, rows: list[dict], stats: dict, figures: bool = True) -> str:
    """Write summary.md (and the figures) and return its text."""
    out = Path(out)
    metrics = metric_columns(study, rows)
    lines = _header(study, rows, stats) + _verdicts(rows)
    axis_tables = per_axis(study, rows, metrics)
    drawn = {a.name for a in study.axes if not a.is_grid}
    for name, table in axis_tables.items():
        label = f"{name} (bin centre)" if name in drawn else name
        lines += _section(f"## Against {name}", [label, "runs", "pass rate"] + [f"mean {m}" for m in metrics],
                          [[r[0], r[1], f"{100 * r[2]:.0f} %"] + r[3:] for r in table])
    for m in metrics:
        for title, head, table in pivots(study, rows, m):
            lines += _section(f"### {m}" + (f" ({title})" if title else ""), head, table)
    named = [r for r in rows if r.get("case")]
    if named:
        cols = [c for c in study.input_columns if c not in ("vehicle", "seed")]
        lines += _section("## Named cases", ["case"] + cols + ["pass"] + metrics,
                          [[r["case"]] + [r.get(c) for c in cols] + [_passed(r)] + [r.get(m) for m in metrics]
                           for r in named])
    if study.kind == "openloop":
        lines += _openloop(rows)
    lines += _worst(study, rows, metrics) + _slowest(study, rows)
    if figures and rows:
        made = _figures(out, study, rows, metrics, axis_tables)
        if made:
            lines += ["## Figures", ""] + [f"- [{m}](figures/{m})" for m in made] + [""]
    text = "\n".join(lines)
    (out / "summary.md").write_text(text)
    return text
