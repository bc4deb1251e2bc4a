"""Load-case campaigns, part 3: envelopes, correlated loads, critical cases,
potato plots and the report.

Everything here works on the case results of :func:`harness.campaign.cases.run_case`
(plain dicts, as read back from ``DIR/cases/<id>.json``), one mount variant
at a time: a mount is a design alternative, so each has its own envelope.

* Totals: every load here is the case's 1-g load (``one_g`` of its result:
  the level-flight trim of its flight point, mass state and mount; taxi: the
  weight at rest on the gear) plus its increment, P = P_1g + ΔP (CS
  25.341(a), the gust increments added to the 1-g loads, and (b)(1),
  P_L = P_L-1g ± U_σ Ā).  A result without ``one_g`` counts as 1-g loads
  of zero.
* Envelope: per station and component the largest maximum and the smallest
  minimum of the totals over the stable cases, with the critical case, its
  1-g value and increment, and the station's six components at that instant
  (gust: the time of the peak; turbulence and taxi: the AMC 25.341
  correlated values U_σ ρ_ij Ā_j, k_σ ρ_ij σ_j, around the 1-g point).
* Critical cases: ranked by how many envelope values (station × component ×
  max/min) they set, then by their criticality, the largest ratio of one of
  their peaks to the envelope value of the same sign.
* Potato plots: per station and component pair, the convex hull of the
  correlated pairs of all gust cases (the hull of the per-case hulls, each
  around its own 1-g point), and the turbulence (and taxi) design ellipses
  centred on their 1-g points with the hull around them, every mount
  variant on one figure, the 1-g points marked.

Why one module of about 700 lines: it is one stage of a campaign, the
post-processing of its case records into envelopes, critical cases and
potato plots, and its parts share the :class:`Accumulator` (the envelope,
the ranking and the hulls are updated together, case by case, in campaign
order, so ties resolve the same way in every path).  The piece that could
move out is the plotting (``plot_potato`` and its content-hash keys).
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .cases import convex_hull, design_ellipse
from .schema import COMPONENT_UNITS, COMPONENTS, Campaign, Case

__all__ = [
    "Accumulator",
    "critical_cases",
    "envelope",
    "one_g_report",
    "plot_potato",
    "postprocess",
    "potato_data",
    "write_critical_csv",
    "write_csv",
    "write_envelope_csv",
    "write_potato_csv",
]

_MOUNT_STYLE = ("C0", "C3", "C2", "C1", "C4", "C5", "C6")
_SOURCE_LINE = {"gust": "-", "turbulence": "--", "taxi": ":"}


def write_csv(path: Path, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> Path:
    """CSV written atomically (temporary name, then rename); floats to 10 digits."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow([f"{v:.10g}" if isinstance(v, (float, np.floating)) else
                        ("" if v is None else v) for v in r])
    os.replace(tmp, path)
    return path


def _stable(res: Mapping) -> bool:
    return bool(res.get("stable", True))


# --------------------------------------------------------------------------
# one pass over the results
# --------------------------------------------------------------------------

RECORD_KEY = "_record"   # marks a case record (:func:`case_record`) among results


def case_record(res: Mapping) -> dict:
    """What :class:`Accumulator` takes from one case's result, as arrays: the
    few kB a worker returns to the driver instead of the result file's text.

    Parameters
    ----------
    res : mapping
        A case result (:func:`harness.campaign.cases.run_case`, or as read
        back from its file).  A record is returned as it is.

    Returns
    -------
    dict
        ``stable``; ``outputs`` (names, in the result's order); ``P`` (n_out,
        4): max, min [N or N m] (increments) and their times t_max, t_min [s]
        (NaN: none, turbulence and taxi); ``corr`` (n_out, 2, 6): the
        station's six components at the max and at the min (increments);
        ``one_g`` (n_out,) [N or N m] (0 where the result has none);
        ``one_g_trim``; ``hulls`` {(station, "a|b"): (2, k) array} (gusts);
        ``cov`` {station: (6, 6) array} and ``design_scale`` [1]
        (turbulence, taxi).  The same numbers as the result (float64).
    """
    if res.get(RECORD_KEY):
        return res
    rec: dict[str, Any] = {RECORD_KEY: 1, "stable": _stable(res)}
    if not rec["stable"]:
        return rec
    pk, cr = res["peaks"], res["correlated"]
    outs = tuple(pk)
    one = res.get("one_g") or {}
    nan = math.nan
    rec["outputs"] = outs
    rec["P"] = np.array([(pk[o]["max"], pk[o]["min"],
                          nan if pk[o].get("t_max") is None else pk[o]["t_max"],
                          nan if pk[o].get("t_min") is None else pk[o]["t_min"])
                         for o in outs], float).reshape(len(outs), 4)
    rec["corr"] = np.array([(cr[o]["max"], cr[o]["min"]) for o in outs],
                           float).reshape(len(outs), 2, len(COMPONENTS))
    rec["one_g"] = np.array([float(one.get(o, 0.0)) for o in outs], float)
    if "one_g_trim" in res:
        rec["one_g_trim"] = res["one_g_trim"]
    if "hulls" in res:
        rec["hulls"] = {(s, key): np.array(h, float).reshape(2, -1)
                        for s, hs in res["hulls"].items() for key, h in hs.items()}
    if "cov" in res:
        rec["cov"] = {s: np.asarray(C, float) for s, C in res["cov"].items()}
        rec["design_scale"] = float(res["design_scale"])
    return rec


class Accumulator:
    """Envelopes, peaks, hulls and ellipses of a campaign, gathered in one pass
    over the case results, so a campaign of any size is post-processed with
    little memory: per case only its peaks (an array of n_out × 2) are kept;
    the hull points of the gust cases are merged into their convex hull as
    they come.  Each case is taken as its record (:func:`case_record`): one
    array comparison per case finds the envelope values it sets.

    Parameters
    ----------
    stations : sequence of str
    pairs : sequence of (str, str)
        Potato pairs (none: no hulls or ellipses gathered).
    mounts : sequence of str or None
        Mount variants; None: one bucket for all cases.
    """

    _MERGE = 4000   # hull points gathered before they are merged into their hull

    def __init__(self, stations: Sequence[str], pairs: Sequence[tuple[str, str]] = (),
                 mounts: Sequence[str] | None = None):
        self.stations = tuple(stations)
        self.pairs = tuple(tuple(p) for p in pairs)
        self.outputs = tuple(f"{s}.{c}" for s in self.stations for c in COMPONENTS)
        keys = [None] if mounts is None else list(mounts)
        self.by_mount = mounts is not None
        self.env = {m: {} for m in keys}
        n = len(self.outputs)
        # per mount: the envelope's totals (n_out, [max, min]) and which are set
        self._best = {m: np.full((n, 2), np.nan) for m in keys}
        self._set = {m: np.zeros((n, 2), bool) for m in keys}
        self.peaks = {m: [] for m in keys}           # [(case, array (n_out, 2))]
        self.hull = {}             # (m, s, pair) -> [[x arrays], [y arrays], n]
        self.ellipses = {}      # (m, s, pair, type) -> [(sa, sb, rho, k, label, x0, y0)]
        self.one_g_points = {}  # (m, s, pair) -> {(x0, y0)}: the 1-g points of the cases
        self.one_g_trim = {}    # m -> {(flight point or taxi label, fuel): trim info}
        self.unstable: list[str] = []
        self._order = {}        # a record's output names -> index into them of self.outputs
        self._pair_cols = [(s, p, 6 * i + COMPONENTS.index(p[0]), 6 * i + COMPONENTS.index(p[1]))
                           for i, s in enumerate(self.stations) for p in self.pairs]

    def _index(self, outs: tuple) -> np.ndarray | None:
        if outs == self.outputs:
            return None
        idx = self._order.get(outs)
        if idx is None:
            pos = {o: k for k, o in enumerate(outs)}
            idx = self._order[outs] = np.array([pos[o] for o in self.outputs])
        return idx

    def add(self, case: Case, res: Mapping) -> None:
        """Take one case's result (or its record, :func:`case_record`)."""
        rec = case_record(res)
        if not rec["stable"]:
            self.unstable.append(case.label)
            return
        m = case.mount if self.by_mount else None
        if m not in self.env:
            return
        env = self.env[m]
        P4, corr, base = rec["P"], rec["corr"], rec["one_g"]
        idx = self._index(rec["outputs"])
        if idx is not None:
            P4, corr, base = P4[idx], corr[idx], base[idx]
        P = base[:, None] + P4[:, :2]                # totals: 1 g + increment
        best, is_set = self._best[m], self._set[m]
        with np.errstate(invalid="ignore"):
            better = ~is_set | np.column_stack([P[:, 0] > best[:, 0], P[:, 1] < best[:, 1]])
        if better.any():
            for j, k in zip(*np.nonzero(better)):
                s, comp = self.outputs[j].rsplit(".", 1)
                bound = ("max", "min")[k]
                i0 = 6 * (j // 6)
                t = P4[j, 2 + k]
                env[(s, comp, bound)] = {
                    "station": s, "component": comp, "bound": bound,
                    "unit": COMPONENT_UNITS[comp], "value": float(P[j, k]),
                    "one_g": float(base[j]), "increment": float(P4[j, k]), "case": case.id,
                    "label": case.label, "type": case.type,
                    "time": None if math.isnan(t) else float(t),
                    "correlated": (base[i0:i0 + 6] + corr[j, k]).tolist()}
            best[better] = P[better]
            is_set |= better
        self.peaks[m].append((case, P))
        d = case.definition
        where = (d.get("flight_point") or str(d.get("runway", "")), d.get("fuel_fraction"))
        if "one_g_trim" in rec:
            self.one_g_trim.setdefault(m, {})[where] = {**rec["one_g_trim"], "type": case.type}
        for s, pair, ja, jb in self._pair_cols:
            a, b = pair
            xa, yb = float(base[ja]), float(base[jb])
            self.one_g_points.setdefault((m, s, pair), set()).add((xa, yb))
            if case.type == "gust":
                hx, hy = rec["hulls"][(s, f"{a}|{b}")]
                acc = self.hull.setdefault((m, s, pair), [[], [], 0])
                acc[0].append(xa + hx)
                acc[1].append(yb + hy)
                acc[2] += hx.size
                if acc[2] > self._MERGE:
                    x, y = convex_hull(np.concatenate(acc[0]), np.concatenate(acc[1]))
                    acc[:] = [[x], [y], x.size]
            elif "cov" in rec:
                C = rec["cov"][s]
                ia, ib = COMPONENTS.index(a), COMPONENTS.index(b)
                sa, sb = math.sqrt(max(C[ia, ia], 0.0)), math.sqrt(max(C[ib, ib], 0.0))
                rho = C[ia, ib] / (sa * sb) if sa > 0.0 and sb > 0.0 else 0.0
                self.ellipses.setdefault((m, s, pair, case.type), []).append(
                    (sa, sb, float(rho), rec["design_scale"], case.label, xa, yb))

    def envelope(self, mount: str | None = None) -> list[dict]:
        """Rows per station, component and bound (see :func:`envelope`)."""
        env = self.env[mount if self.by_mount else None]
        rows = []
        for s in self.stations:
            for comp in COMPONENTS:
                for bound in ("max", "min"):
                    e = env.get((s, comp, bound))
                    rows.append(dict(e) if e is not None else {
                        "station": s, "component": comp, "bound": bound,
                        "unit": COMPONENT_UNITS[comp], "value": None, "one_g": None,
                        "increment": None, "case": None,
                        "label": None, "type": None, "time": None, "correlated": None})
        return rows

    def critical(self, n: int, mount: str | None = None) -> list[dict]:
        """The ``n`` most critical cases (see :func:`critical_cases`)."""
        m = mount if self.by_mount else None
        env = self.env[m]
        E = np.array([[env[(s, c, "max")]["value"] if (s, c, "max") in env else np.nan,
                       env[(s, c, "min")]["value"] if (s, c, "min") in env else np.nan]
                      for s, c in (o.rsplit(".", 1) for o in self.outputs)])
        names = [f"{s} {c}" for s, c in (o.rsplit(".", 1) for o in self.outputs)]
        sets_of: dict[str, list[str]] = {}      # case id -> the envelope values it sets
        for nm, o in zip(names, self.outputs):
            s, c = o.rsplit(".", 1)
            for b in ("max", "min"):
                e = env.get((s, c, b))
                if e is not None:
                    sets_of.setdefault(e["case"], []).append(f"{nm} {b}")
        lst = self.peaks[m]
        rows = []
        if lst:
            Ps = np.stack([P for _, P in lst])                  # (cases, n_out, 2)
            with np.errstate(invalid="ignore", divide="ignore"):
                R = np.where(np.column_stack([E[:, 0] > 0.0, E[:, 1] < 0.0]), Ps / E, 0.0)
            R = np.nan_to_num(R, nan=0.0).reshape(len(lst), -1)
            ks = np.argmax(R, axis=1) if R.shape[1] else np.zeros(len(lst), int)
            crits = (R[np.arange(len(lst)), ks] if R.shape[1]
                     else np.zeros(len(lst)))
            for order, ((case, _), k, crit) in enumerate(zip(lst, ks.tolist(), crits.tolist())):
                where = f"{names[k // 2]} {('max', 'min')[k % 2]}" if crit > 0.0 else ""
                sets = list(sets_of.get(case.id, ()))
                rows.append({"case": case.id, "label": case.label, "type": case.type,
                             "mount": case.mount, "n_set": len(sets), "sets": sets,
                             "criticality": max(crit, 0.0), "most_critical_for": where,
                             "_order": order})
        rows.sort(key=lambda d: (-d["n_set"], -d["criticality"], d["_order"]))
        out = rows[:n]
        for i, d in enumerate(out, 1):
            d["rank"] = i
            d.pop("_order")
        return out

    def potato(self, station: str, pair: tuple[str, str], mount: str | None = None,
               n_ellipse: int = 181) -> dict:
        """The data of one potato plot for one mount (see :func:`potato_data`)."""
        m = mount if self.by_mount else None
        pair = tuple(pair)
        out: dict[str, Any] = {"units": (COMPONENT_UNITS[pair[0]], COMPONENT_UNITS[pair[1]])}
        acc = self.hull.get((m, station, pair))
        out["gust"] = (convex_hull(np.concatenate(acc[0]), np.concatenate(acc[1]))
                       if acc and acc[2] else None)
        out["one_g"] = sorted(self.one_g_points.get((m, station, pair), ()))
        for t in ("turbulence", "taxi"):
            el = self.ellipses.get((m, station, pair, t))
            if not el:
                out[t] = None
                continue
            ells = []
            for sa, sb, rho, k, lab, x0, y0 in el:
                ex, ey = design_ellipse(sa, sb, rho, k, n_ellipse)
                ells.append((x0 + ex, y0 + ey, lab))
            X = np.concatenate([e[0] for e in ells])
            Y = np.concatenate([e[1] for e in ells])
            out[t] = {"hull": convex_hull(X, Y), "ellipses": ells}
        return out


# --------------------------------------------------------------------------
# envelope and critical cases
# --------------------------------------------------------------------------

def _accumulate(cases, results, stations, pairs=(), mount=None) -> Accumulator:
    acc = Accumulator(stations, pairs, None)
    for c in cases:
        if (mount is None or c.mount == mount) and c.id in results:
            acc.add(c, results[c.id])
    return acc


def envelope(cases: Sequence[Case], results: Mapping[str, Mapping], stations: Sequence[str],
             mount: str | None = None) -> list[dict]:
    """Envelope of every station's six components over the stable cases of a mount.

    Parameters
    ----------
    cases : sequence of Case
    results : mapping
        Case id -> result (cases without a result are skipped).
    stations : sequence of str
    mount : str, optional
        Only the cases of this mount variant (default: all cases).

    Returns
    -------
    list of dict
        Per station, component and bound (``max``, ``min``): ``value``
        [N or N m] the total (1 g + increment), ``one_g`` and ``increment``
        of the critical case, ``unit``, ``case`` (id), ``label``, ``type``,
        ``time`` [s] (gust) or None, ``correlated`` (the station's six
        components at that instant, totals, order :data:`COMPONENTS`).  ``case`` is None when no
        stable case of the mount has a result.  Ties go to the first case in
        campaign order.
    """
    return _accumulate(cases, results, stations, (), mount).envelope()


def critical_cases(cases: Sequence[Case], results: Mapping[str, Mapping],
                   env: Sequence[Mapping] | None, n: int, mount: str | None = None,
                   stations: Sequence[str] | None = None) -> list[dict]:
    """The ``n`` most critical cases of a mount.

    Each stable case gets ``n_set``, the number of envelope values it sets,
    and ``criticality`` [1], the largest ratio over the stations' components
    of its maximum to the envelope maximum (where that is > 0) and of its
    minimum to the envelope minimum (where < 0): 1 for a case that sets a
    value.  Ranked by ``n_set``, then ``criticality`` (descending), then
    campaign order.  (``env`` is accepted for symmetry with :func:`envelope`;
    the envelope is recomputed from the same results.)
    """
    if stations is None:
        first = next(results[c.id] for c in cases if c.id in results)
        stations = list(dict.fromkeys(o.rsplit(".", 1)[0] for o in first["peaks"]))
    return _accumulate(cases, results, stations, (), mount).critical(n)


def potato_data(cases: Sequence[Case], results: Mapping[str, Mapping], station: str,
                pair: tuple[str, str], mount: str, n_ellipse: int = 181) -> dict:
    """The correlated-load data of one potato plot for one mount.

    Returns
    -------
    dict
        ``gust``: hull (x, y) of all gust cases' trajectories, each around
        its 1-g point (None without gust cases); ``turbulence``, ``taxi``:
        the hull around the design ellipses (centred on their 1-g points)
        and the list of ellipses [(x, y, label), ...]; ``one_g``: the 1-g
        points [(x, y), ...]; units of the two components (N or N m).  All
        totals: 1-g plus increment.
    """
    return _accumulate(cases, results, [station], [tuple(pair)], mount).potato(
        station, pair, None, n_ellipse)


def _closed(x, y):
    x, y = np.asarray(x, float), np.asarray(y, float)
    return np.r_[x, x[:1]], np.r_[y, y[:1]]


def _scale(unit: str) -> tuple[float, str]:
    return (1e-3, "kN") if unit == "N" else (1e-3, "kN m")


def plot_potato(path: Path, station: str, pair: tuple[str, str],
                data: Mapping[str, Mapping], env: Mapping[str, Sequence[Mapping]],
                title: str = "") -> Path:
    """One potato plot: every mount's gust hull (solid), turbulence design
    ellipses and their hull (dashed), taxi (dotted), and the envelope points
    of the two components (markers: the critical case's correlated pair)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a, b = pair
    ka, ua = _scale(COMPONENT_UNITS[a])
    kb, ub = _scale(COMPONENT_UNITS[b])
    fig, ax = plt.subplots(figsize=(7.6, 7.0))
    fig.subplots_adjust(left=0.12, right=0.97, top=0.91, bottom=0.22)
    ia, ib = COMPONENTS.index(a), COMPONENTS.index(b)
    for m_i, (mount, d) in enumerate(data.items()):
        col = _MOUNT_STYLE[m_i % len(_MOUNT_STYLE)]
        if d.get("gust") is not None:
            x, y = _closed(*d["gust"])
            ax.plot(x * ka, y * kb, color=col, ls="-", lw=1.6, label=f"{mount}: gusts (hull)")
        for t in ("turbulence", "taxi"):
            dt = d.get(t)
            if dt is None:
                continue
            for ex, ey, _ in dt["ellipses"]:
                ax.plot(ex * ka, ey * kb, color=col, ls=_SOURCE_LINE[t], lw=0.5, alpha=0.35)
            x, y = _closed(*dt["hull"])
            what = "turbulence ellipses U_σ Ā, ρ" if t == "turbulence" else "taxi ellipses k_σ σ, ρ"
            ax.plot(x * ka, y * kb, color=col, ls=_SOURCE_LINE[t], lw=1.4,
                    label=f"{mount}: {what} (hull)")
        if d.get("one_g"):
            gx, gy = zip(*d["one_g"])
            ax.plot(np.array(gx) * ka, np.array(gy) * kb, ls="none", marker="+", ms=9,
                    color=col, label=f"{mount}: 1-g points (trim)")
        pts = [e for e in env.get(mount, ()) if e["station"] == station
               and e["component"] in (a, b) and e["case"] is not None]
        if pts:
            px = [e["correlated"][ia] * ka for e in pts]
            py = [e["correlated"][ib] * kb for e in pts]
            ax.plot(px, py, ls="none", marker="o", ms=5, mfc="none", color=col,
                    label=f"{mount}: envelope points of {a}, {b}")
    ax.axhline(0.0, color="0.7", lw=0.6)
    ax.axvline(0.0, color="0.7", lw=0.6)
    ax.set_xlabel(f"{a} at {station}, 1 g + increment [{ua}]")
    ax.set_ylabel(f"{b} at {station}, 1 g + increment [{ub}]")
    ax.set_title(title or f"Correlated loads at {station}: {a} vs {b}", fontsize=10)
    ax.grid(True, alpha=0.3)
    # a fixed place below the axes ("best" searches every line: slow on many points)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2,
              frameon=False)
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.replace(tmp, path)
    return path


#: ``potato/`` record of the figures drawn: PNG name -> the SHA-256 of what it shows
PLOTS_NAME = "plots.json"


def _plot_key(station: str, pair: tuple[str, str], data: Mapping[str, Mapping],
              env: Mapping[str, Sequence[Mapping]], title: str) -> str:
    """SHA-256 of everything one potato figure draws (:func:`plot_potato`):
    its data (hulls, ellipses, 1-g points, every number's repr), the envelope
    points, the title, and the code that draws it (this module's bytes and
    matplotlib's version).  The same key: the same figure, not drawn again."""
    import hashlib
    import json
    from importlib.metadata import PackageNotFoundError, version

    def plain(x):
        if isinstance(x, np.ndarray):
            return x.tolist()
        if isinstance(x, Mapping):
            return {str(k): plain(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [plain(v) for v in x]
        return x

    try:
        mpl = version("matplotlib")
    except PackageNotFoundError:
        mpl = None
    a, b = pair
    pts = {m: [e["correlated"] for e in lst if e["station"] == station
               and e["component"] in (a, b) and e["case"] is not None] for m, lst in env.items()}
    h = hashlib.sha256(Path(__file__).read_bytes())
    h.update(json.dumps([station, list(pair), plain(data), pts, title, mpl]).encode())
    return h.hexdigest()


def _read_plot_keys(pdir: Path) -> dict:
    import json
    try:
        keys = json.loads((pdir / PLOTS_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    if not isinstance(keys, dict):
        return {}
    return {k: v for k, v in keys.items() if isinstance(k, str) and isinstance(v, str)}


def _write_plot_keys(pdir: Path, keys: Mapping[str, str]) -> None:
    import json
    path = pdir / PLOTS_NAME
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(dict(keys), indent=1) + "\n", encoding="utf-8")
    os.replace(tmp, path)


# --------------------------------------------------------------------------
# tables
# --------------------------------------------------------------------------

def write_envelope_csv(path: Path, env_by_mount: Mapping[str, Sequence[Mapping]]) -> Path:
    """``envelope.csv``: one row per mount, station, component and bound:
    ``value`` the total load (1 g + increment), ``one_g`` the critical case's
    1-g load and ``increment`` its increment, all in ``unit``."""
    header = (["mount", "station", "component", "bound", "value", "one_g", "increment", "unit",
               "case_id", "case_type", "case_label", "time [s]"]
              + [f"correlated {c} [{COMPONENT_UNITS[c]}]" for c in COMPONENTS])
    rows = []
    for mount, env in env_by_mount.items():
        for e in env:
            corr = e["correlated"] or [None] * 6
            rows.append([mount, e["station"], e["component"], e["bound"], e["value"],
                         e.get("one_g"), e.get("increment"), e["unit"], e["case"], e["type"],
                         e["label"], e["time"], *corr])
    return write_csv(path, header, rows)


def write_critical_csv(path: Path, crit_by_mount: Mapping[str, Sequence[Mapping]]) -> Path:
    """``critical_cases.csv``: the critical cases of every mount."""
    header = ["mount", "rank", "case_id", "case_type", "case_label", "n_envelope_values_set",
              "criticality [1]", "most_critical_for", "envelope values set"]
    rows = [[m, d["rank"], d["case"], d["type"], d["label"], d["n_set"], d["criticality"],
             d["most_critical_for"], "; ".join(d["sets"])]
            for m, lst in crit_by_mount.items() for d in lst]
    return write_csv(path, header, rows)


def write_potato_csv(path: Path, station: str, pair: tuple[str, str],
                     data: Mapping[str, Mapping]) -> Path:
    """The hull vertices of one potato plot, every mount and source."""
    a, b = pair
    header = ["mount", "source", "vertex", f"{a} [{COMPONENT_UNITS[a]}]",
              f"{b} [{COMPONENT_UNITS[b]}]"]
    rows = []
    for mount, d in data.items():
        for i, (x, y) in enumerate(d.get("one_g") or ()):
            rows.append([mount, "1-g point", i, x, y])
        if d.get("gust") is not None:
            for i, (x, y) in enumerate(zip(*d["gust"])):
                rows.append([mount, "gust hull", i, x, y])
        for t in ("turbulence", "taxi"):
            if d.get(t) is not None:
                for i, (x, y) in enumerate(zip(*d[t]["hull"])):
                    rows.append([mount, f"{t} ellipse hull", i, x, y])
    return write_csv(path, header, rows)


# --------------------------------------------------------------------------
# everything
# --------------------------------------------------------------------------

def postprocess(camp: Campaign, cases: Sequence[Case], load: Callable[[Case], Mapping | None],
                out: Path, plots: bool = True,
                accumulated: tuple[Accumulator, int] | None = None) -> dict:
    """Envelopes, critical cases and potato plots of a campaign into ``out``.

    Parameters
    ----------
    camp : Campaign
    cases : sequence of Case
    load : callable
        Case -> its result, or None when it has none (read one at a time:
        only an :class:`Accumulator` is kept in memory).
    out : Path
    plots : bool
        Write the potato PNGs: only those whose content changed (each
        figure's inputs hashed, :data:`PLOTS_NAME`); the others are kept.
    accumulated : (Accumulator, int), optional
        Every case already taken, in campaign order, and their number (the
        driver feeds the records as they arrive): ``load`` is not called.

    Returns
    -------
    dict
        ``envelope`` and ``critical`` per mount, ``unstable`` (labels of the
        cases left out), ``n_results``, ``files`` (name -> path relative to
        ``out``), ``potatoes`` [(station, pair, png, csv)].
    """
    out = Path(out)
    mounts = [m.name for m in camp.mounts]
    if accumulated is not None:
        acc, n_results = accumulated
    else:
        acc = Accumulator(camp.stations, camp.potato_pairs, mounts)
        n_results = 0
        for c in cases:
            r = load(c)
            if r is not None:
                acc.add(c, r)
                n_results += 1
    env = {m: acc.envelope(m) for m in mounts}
    crit = {m: acc.critical(camp.n_critical, m) for m in mounts}
    files = {"envelope": write_envelope_csv(out / "envelope.csv", env).name,
             "critical_cases": write_critical_csv(out / "critical_cases.csv", crit).name}
    potatoes = []
    pdir = out / "potato"
    pdir.mkdir(exist_ok=True)
    drawn = _read_plot_keys(pdir) if plots else {}
    keys = {}
    for s in camp.stations:
        for pair in camp.potato_pairs:
            data = {m: acc.potato(s, pair, m) for m in mounts}
            stem = f"potato_{s}_{pair[0]}-{pair[1]}"
            pc = write_potato_csv(pdir / f"{stem}.csv", s, pair, data)
            png = None
            if plots:
                title = f"{camp.name}\ncorrelated {pair[0]}–{pair[1]} at {s}"
                png = pdir / f"{stem}.png"
                keys[png.name] = _plot_key(s, pair, data, env, title)
                if drawn.get(png.name) != keys[png.name] or not png.is_file():
                    plot_potato(png, s, pair, data, env, title)
            potatoes.append((s, pair, png.relative_to(out).as_posix() if png else None,
                             pc.relative_to(out).as_posix()))
    if plots:
        _write_plot_keys(pdir, keys)
    return {"envelope": env, "critical": crit, "files": files, "potatoes": potatoes,
            "unstable": acc.unstable, "n_results": n_results, "one_g_trim": acc.one_g_trim}


def one_g_report(camp: Campaign, post: Mapping) -> list[str]:
    """The report's Markdown lines on the 1-g state: the trim of every flight
    point and mass state, and each envelope value as 1 g + increment [kN,
    kN m]."""
    L = ["## The 1-g state\n",
         ("Level flight at n = 1 (`python -m harness trim`): lift = weight, no pitching moment "
          "(the horizontal tail's incidence the control), the flexible structure's static "
          "deformation and the engines' weight on their pylons; taxi: the weight at rest on "
          "the gear.  Half aircraft.  Not modelled: camber, twist and incidence settings, "
          "fuselage lift, wing downwash at the tail, drag and thrust.\n"),
         ("| mount | flight point | fuel [1] | alpha [deg] | tail incidence [deg] | "
          "lift = weight [kN] |"), "|---|---|---|---|---|---|"]
    for m in (mv.name for mv in camp.mounts):
        for (where, ff), t in sorted(post.get("one_g_trim", {}).get(m, {}).items(),
                                     key=lambda kv: (kv[1]["type"] == "taxi", str(kv[0][0]),
                                                     kv[0][1] or 0.0)):
            if "alpha_deg" in t:
                L.append(f"| {m} | {where} | {ff:g} | {t['alpha_deg']:.3f} | "
                         f"{t['tail_incidence_deg']:.3f} | {t['lift_N'] / 1e3:.1f} |")
            else:
                L.append(f"| {m} | taxi, {where} | {ff:g} | – | – | on the gear: "
                         f"{t['weight_N'] / 1e3:.1f} |")
    L += ["", "## Envelopes: 1 g + increment\n",
          ("Each envelope value (total) as the 1-g load of its critical case's flight point, "
           "mass state and mount plus that case's increment [kN, kN m].\n"),
          "| mount | station | comp. | max = 1 g + increment | min = 1 g + increment |",
          "|---|---|---|---|---|"]

    def cell(e):
        if e is None or e["value"] is None:
            return "–"
        return (f"{e['value'] / 1e3:.4g} = {e['one_g'] / 1e3:.4g} "
                f"{'+' if e['increment'] >= 0 else '−'} {abs(e['increment']) / 1e3:.4g}")
    for m, env in post["envelope"].items():
        idx = {(e["station"], e["component"], e["bound"]): e for e in env}
        for st in camp.stations:
            for c in COMPONENTS:
                L.append(f"| {m} | {st} | {c} | {cell(idx.get((st, c, 'max')))} | "
                         f"{cell(idx.get((st, c, 'min')))} |")
    L.append("")
    return L
