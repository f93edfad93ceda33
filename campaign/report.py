"""The report of a campaign table: histograms, metric vs factor, stability map, worst runs with their commands.

``tiltrotor campaign report DIR -o report.html`` writes one self-contained HTML
page (figures inlined as PNG); ``-o report.png`` one figure of the same plots
(the worst runs then go to the terminal). Metrics are summarised over the
stable flights only (a diverged flight's MSE says only that it diverged); the
stable fraction is a panel of its own.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
import shlex
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dynamics.config import ParamError, load_yaml_mapping

from .spec import DISTURBANCE_FACTORS, override_text
from .table import MANIFEST, metric_columns, read_table

HEADLINE = ("mse.x", "mse.y", "mse.z", "mse.psi", "max_swing.g1", "max_swing.g2", "saturation_s",
            "est_err.p95.x", "est_err.p95.y", "est_err.p95.z")
POSITION_MSE = "mse.xyz"          # derived: mse.x + mse.y + mse.z, the default ranking of the worst runs
MAX_LEVELS = 12                   # a factor with more distinct values is binned (quantile bins)
BINS = 8


@dataclass
class Table:
    """A campaign's table with what the report needs from its manifest."""

    directory: Path
    manifest: dict
    columns: list[str]
    rows: list[dict]

    @property
    def factors(self) -> list[str]:
        return [f["name"] for f in self.manifest.get("factors", [])]

    @property
    def metrics(self) -> list[str]:
        return [m for m in metric_columns(self.rows, self.factors) if m != "rate_hz" and self.numeric(m)]

    def numeric(self, col: str) -> bool:
        return any(isinstance(r.get(col), (int, float)) and not isinstance(r.get(col), bool) for r in self.rows)

    def groups(self) -> list[tuple[str, str]]:
        """Distinct (controller, estimator) pairs in table order."""
        return list(dict.fromkeys((r["controller"], r["estimator"]) for r in self.rows))

    def label(self, group: tuple[str, str]) -> str:
        ests = {g[1] for g in self.groups()}
        return group[0].upper() + (f" / {group[1]}" if len(ests) > 1 else "")

    def dimensions(self) -> list[str]:
        """What varies: the factors, then controller and estimator when more than one."""
        dims = list(self.factors)
        for col in ("controller", "estimator"):
            if len({r[col] for r in self.rows}) > 1:
                dims.append(col)
        return dims


def load(directory: str | Path) -> Table:
    """The table and manifest of a campaign output directory."""
    d = Path(directory)
    cols, rows = read_table(d)
    mpath = d / MANIFEST
    if not mpath.is_file():
        raise ParamError(mpath, None, "missing (the directory was not written by `tiltrotor campaign run`)")
    m = json.loads(mpath.read_text(encoding="utf-8"))
    for r in rows:
        if all(isinstance(r.get(k), (int, float)) for k in ("mse.x", "mse.y", "mse.z")):
            r[POSITION_MSE] = r["mse.x"] + r["mse.y"] + r["mse.z"]
    return Table(d, m, cols, rows)


def values(rows: list[dict], col: str) -> np.ndarray:
    out = [r.get(col) for r in rows]
    return np.array([float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else np.nan for v in out])


def levels(t: Table, col: str) -> tuple[list, list[str], callable]:
    """The x positions of a dimension: (levels, their labels, row -> level index or None).

    At most :data:`MAX_LEVELS` distinct values are kept as they are; more (a Latin
    hypercube's) are cut into :data:`BINS` quantile bins labelled by their centres.
    """
    raw = [r.get(col) for r in t.rows]
    distinct = list(dict.fromkeys(v for v in raw if v is not None))
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in distinct)
    if numeric:
        distinct.sort()
    if not numeric or len(distinct) <= MAX_LEVELS:
        index = {repr(v): i for i, v in enumerate(distinct)}
        return distinct, [f"{v:.4g}" if numeric else str(v) for v in distinct], \
            lambda r: index.get(repr(r.get(col)))
    edges = np.quantile(np.array(distinct, float), np.linspace(0, 1, BINS + 1))
    centres = 0.5 * (edges[1:] + edges[:-1])

    def which(r):
        v = r.get(col)
        return None if v is None else int(min(np.searchsorted(edges, v, side="right") - 1, BINS - 1))
    return list(centres), [f"{c:.4g}" for c in centres], which


def plot_histograms(t: Table, fig, metrics: list[str]) -> None:
    """One histogram per metric over the stable flights, one outline per law/estimator."""
    metrics = [m for m in metrics if np.isfinite(values([r for r in t.rows if r["stable"]], m)).any()]
    if not metrics:
        fig.suptitle("no stable flight with finite metrics")
        return
    ncol = min(4, len(metrics))
    axes = np.atleast_1d(fig.subplots(math.ceil(len(metrics) / ncol), ncol, squeeze=False)).ravel()
    for ax, m in zip(axes, metrics):
        allv = values([r for r in t.rows if r["stable"]], m)
        allv = allv[np.isfinite(allv)]
        bins = np.histogram_bin_edges(allv, bins=min(20, max(5, int(np.sqrt(len(allv))))))
        for g in t.groups():
            v = values([r for r in t.rows if r["stable"] and (r["controller"], r["estimator"]) == g], m)
            v = v[np.isfinite(v)]
            if len(v):
                ax.hist(v, bins=bins, histtype="step", linewidth=1.4, label=t.label(g))
        ax.set_title(m, fontsize=9)
        ax.tick_params(labelsize=7)
    for ax in axes[len(metrics):]:
        ax.set_visible(False)
    if len(t.groups()) > 1:
        axes[0].legend(fontsize=7)
    fig.suptitle("metrics over the stable flights")


def plot_factor(t: Table, fig, factor: str, metrics: list[str]) -> None:
    """Each metric against ``factor``: median and 10-90 % band per law/estimator, flights as dots; stable fraction."""
    lv, labels, which = levels(t, factor)
    x = np.arange(len(lv))
    metrics = [m for m in metrics if np.isfinite(values([r for r in t.rows if r["stable"]], m)).any()]
    panels = [*metrics, "stable fraction"]
    ncol = min(4, len(panels))
    axes = np.atleast_1d(fig.subplots(math.ceil(len(panels) / ncol), ncol, squeeze=False)).ravel()
    for gi, g in enumerate(t.groups()):
        rows = [r for r in t.rows if (r["controller"], r["estimator"]) == g]
        per = [[r for r in rows if which(r) == i] for i in range(len(lv))]
        for ax, m in zip(axes, panels):
            if m == "stable fraction":
                frac = [np.mean([bool(r["stable"]) for r in p]) if p else np.nan for p in per]
                ax.plot(x, frac, "o-", label=t.label(g))
                ax.set_ylim(-0.05, 1.05)
                continue
            med, lo, hi = (np.full(len(lv), np.nan) for _ in range(3))
            for i, p in enumerate(per):
                v = values([r for r in p if r["stable"]], m)
                v = v[np.isfinite(v)]
                if len(v):
                    med[i], lo[i], hi[i] = np.median(v), np.quantile(v, 0.1), np.quantile(v, 0.9)
                    jitter = (gi - (len(t.groups()) - 1) / 2) * 0.08
                    ax.plot(np.full(len(v), i + jitter), v, ".", alpha=0.3, markersize=3, color=f"C{gi}")
            ax.plot(x, med, "-", color=f"C{gi}", label=t.label(g))
            ax.fill_between(x, lo, hi, color=f"C{gi}", alpha=0.2)
    for ax, m in zip(axes, panels):
        ax.set_title(m, fontsize=9)
        ax.set_xticks(x, labels, fontsize=7, rotation=45 if len(lv) > 6 else 0)
        ax.tick_params(axis="y", labelsize=7)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    if len(t.groups()) > 1:
        axes[len(panels) - 1].legend(fontsize=7)            # on the stable-fraction panel
    fig.suptitle(f"against {factor} (median, 10-90 % band, stable flights)")


def plot_stability_map(t: Table, fig, a: str, b: str) -> None:
    """Fraction of stable flights over two dimensions (factors, controller, estimator), one cell per level pair."""
    la, ta, wa = levels(t, a)
    lb, tb, wb = levels(t, b)
    n = np.zeros((len(lb), len(la)))
    ok = np.zeros_like(n)
    for r in t.rows:
        i, j = wb(r), wa(r)
        if i is None or j is None:
            continue
        n[i, j] += 1
        ok[i, j] += bool(r["stable"])
    frac = np.where(n > 0, ok / np.maximum(n, 1), np.nan)
    ax = fig.subplots()
    im = ax.imshow(frac, origin="lower", cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
    for i in range(len(lb)):
        for j in range(len(la)):
            if n[i, j]:
                ax.text(j, i, f"{int(ok[i, j])}/{int(n[i, j])}", ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(la)), ta, fontsize=7, rotation=45 if len(la) > 6 else 0)
    ax.set_yticks(range(len(lb)), tb, fontsize=7)
    ax.set_xlabel(a)
    ax.set_ylabel(b)
    fig.colorbar(im, ax=ax, label="stable fraction")
    fig.suptitle(f"stability map: {a} x {b} (stable / flown)")


# ---------------------------------------------------------------------------- worst runs

def scenario_variant(t: Table, row: dict, out_dir: Path) -> str:
    """A scenario file with this row's disturbance scale (``tiltrotor sim`` has no flag for it)."""
    import yaml

    from sim.scenario import load_scenario

    sc = load_scenario(row["scenario"])
    raw = load_yaml_mapping(sc.source)
    own = (raw.get("extra") or {}).get("disturbance_scale") or {}
    s = float(row.get("disturbance.scale") or 1.0)
    scale = {ax: float(own.get(ax, 1.0)) * s * float(row.get(f"disturbance.{ax}") or 1.0) for ax in "xyz"}
    raw["extra"] = {**(raw.get("extra") or {}), "disturbance_scale": scale}
    raw["name"] = sc.name
    path = out_dir / "scenarios" / f"{t.manifest['campaign']}-flight{row['flight']}.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"# flight {row['flight']} of campaign {t.manifest['campaign']}: {sc.name} with its disturbance "
                    f"steps scaled by {scale}\n" + yaml.safe_dump(raw, sort_keys=False), encoding="utf-8")
    return str(path)


def reproduce_command(t: Table, row: dict, out_dir: Path | None = None) -> str:
    """The ``tiltrotor sim`` command that flies this row's flight alone (same metrics as its row)."""
    m = t.manifest
    target = row["scenario"]
    if any(row.get(f) is not None for f in DISTURBANCE_FACTORS):
        target = scenario_variant(t, row, out_dir or t.directory)
    parts = ["tiltrotor", "sim", target, "--controller", row["controller"], "--estimator", row["estimator"],
             "--seed", str(row["seed"])]
    if m.get("duration"):
        parts += ["--duration", f"{m['duration']:g}"]
    if m.get("gains"):
        parts += ["--gains", m["gains"]]
    if m.get("rate_hz"):
        parts += ["--rate", f"{m['rate_hz']:g}"]
    for item in m.get("set", []):
        parts += ["--set", item]
    for f in t.factors:
        if f not in DISTURBANCE_FACTORS and row.get(f) is not None:
            parts += ["--set", f"{f}={override_text(row[f])}"]
    return shlex.join(parts)


def worst(t: Table, n: int = 10, by: str = POSITION_MSE) -> list[dict]:
    """The ``n`` worst flights: failed or unstable first (earliest stop first), then the largest ``by``."""
    if by not in t.metrics and by != POSITION_MSE:
        raise ParamError("--by", by, f"not a metric of this table (known: {', '.join([POSITION_MSE, *t.metrics])})")

    def key(r):
        v = r.get(by)
        v = float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else math.inf
        return (bool(r["stable"]), -(v if r["stable"] else -(r.get("t_end") or 0.0)))
    return sorted(t.rows, key=key)[:n]


# ---------------------------------------------------------------------------- output

def summary(t: Table) -> list[dict]:
    """Per law/estimator: flights, stable, failed (worker lost or raised)."""
    out = []
    for g in t.groups():
        rows = [r for r in t.rows if (r["controller"], r["estimator"]) == g]
        out.append({"controller": g[0], "estimator": g[1], "flights": len(rows),
                    "stable": sum(bool(r["stable"]) for r in rows),
                    "failed": sum(r["status"] in ("failed", "error") for r in rows)})
    return out


def _figures(t: Table, map_dims: tuple[str, str] | None, all_metrics: bool):
    """(title, draw(fig), height in inches) of every section."""
    head = [m for m in HEADLINE if m in t.metrics] or t.metrics[:8]
    secs = [("Histograms", lambda fig: plot_histograms(t, fig, t.metrics if all_metrics else head),
             2.2 * math.ceil(len(t.metrics if all_metrics else head) / 4) + 0.6)]
    for f in t.factors:
        secs.append((f"Against {f}", lambda fig, f=f: plot_factor(t, fig, f, head),
                     2.4 * math.ceil((len(head) + 1) / 4) + 0.6))
    dims = t.dimensions()
    if map_dims is None and len(dims) >= 2:
        map_dims = (dims[0], dims[1])
    if map_dims is not None:
        for d in map_dims:
            if d not in t.columns:
                raise ParamError("--map", d, f"not a column of this table (varied: {', '.join(dims) or 'nothing'})")
        secs.append(("Stability map", lambda fig: plot_stability_map(t, fig, *map_dims), 4.0))
    return secs


def write_report(directory: str | Path, out: str | Path | None = None, *, n_worst: int = 10,
                 by: str = POSITION_MSE, map_dims: tuple[str, str] | None = None) -> tuple[Path, list[dict]]:
    """Write the report of ``directory`` to ``out`` (``.html`` or ``.png``); returns it and the worst runs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = load(directory)
    out = Path(out) if out else t.directory / "report.html"
    if out.suffix.lower() not in (".html", ".png"):
        raise ParamError("-o", str(out), "the report is .html or .png")
    out.parent.mkdir(parents=True, exist_ok=True)
    worst_rows = worst(t, n_worst, by)
    bad = [{"flight": r["flight"], "point": r["point"], "controller": r["controller"], "estimator": r["estimator"],
            "seed": r["seed"], **{f: r.get(f) for f in t.factors}, "status": r["status"], "reason": r["reason"],
            by: r.get(by), "command": reproduce_command(t, r, out.parent)} for r in worst_rows]
    html_mode = out.suffix.lower() == ".html"
    secs = _figures(t, map_dims, all_metrics=html_mode)
    if not html_mode:
        fig = plt.figure(figsize=(13, sum(h for _, _, h in secs)), layout="constrained")
        subs = np.atleast_1d(fig.subfigures(len(secs), 1, height_ratios=[h for _, _, h in secs]))
        for sub, (_, draw, _) in zip(subs, secs):
            draw(sub)
        fig.savefig(out, dpi=90)
        plt.close(fig)
        return out, bad
    parts = []
    for title, draw, h in secs:
        fig = plt.figure(figsize=(13, h), layout="constrained")
        draw(fig)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=80)
        plt.close(fig)
        parts.append(f"<h2>{html.escape(title)}</h2>\n<img alt='{html.escape(title)}' "
                     f"src='data:image/png;base64,{base64.b64encode(buf.getvalue()).decode()}'>")
    m = t.manifest
    srows = "".join(f"<tr><td>{html.escape(s['controller'])}</td><td>{html.escape(s['estimator'])}</td>"
                    f"<td>{s['flights']}</td><td>{s['stable']}</td><td>{s['failed']}</td></tr>" for s in summary(t))
    wrows = "".join(
        f"<tr><td>{b['flight']}</td><td>{html.escape(b['controller'])}</td><td>{b['seed']}</td>"
        f"<td>{html.escape(', '.join(f'{f}={b[f]}' for f in t.factors))}</td><td>{html.escape(b['status'])} "
        f"{html.escape(str(b['reason'] or ''))}</td><td>{_fmt(b[by])}</td><td><code>{html.escape(b['command'])}"
        f"</code></td></tr>" for b in bad)
    page = f"""<!doctype html>
<html><head><meta charset="utf-8"><title>campaign {html.escape(m['campaign'])}</title>
<style>body{{font-family:sans-serif;max-width:1300px;margin:auto}} td,th{{border:1px solid #ccc;padding:2px 6px}}
table{{border-collapse:collapse;font-size:13px}} code{{font-size:12px}} img{{max-width:100%}}</style></head><body>
<h1>Campaign {html.escape(m['campaign'])}</h1>
<p>{html.escape(m.get('description') or '')}</p>
<p>{len(t.rows)} of {m['flights']} flights in <code>{html.escape(str(t.directory / 'table.csv'))}</code>;
{html.escape(str(m.get('scenario') or m.get('mission')))}, design {html.escape(m['design'])},
seeds {len(m['seeds'])} per point, code {html.escape(m.get('code_version', ''))}.</p>
<table><tr><th>law</th><th>estimator</th><th>flights</th><th>stable</th><th>failed</th></tr>{srows}</table>
{''.join(parts)}
<h2>Worst runs (by {html.escape(by)}; unstable first)</h2>
<table><tr><th>flight</th><th>law</th><th>seed</th><th>values</th><th>status</th><th>{html.escape(by)}</th>
<th>reproduce alone</th></tr>{wrows}</table>
</body></html>
"""
    out.write_text(page, encoding="utf-8")
    return out, bad


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else html.escape(str(v))
