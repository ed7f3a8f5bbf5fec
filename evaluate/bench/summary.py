"""A bench summary on disk and on screen: ``summary.json`` (full precision) and the ``summary.md`` tables."""

from pathlib import Path

from .. import results
from ..vsd import VSD_DELTA
from .writing import SCENE_STATUSES


def summary_table(summary):
    """The summary as a Markdown table: one row per variant and object, both assignments and denominators."""
    op = summary["operating_point"]
    head = ("| estimator | part | top-1 recall | total recall, Hungarian | total recall, greedy "
            "| total Hungarian, all instances | total greedy, all instances | AR_MSSD | AR_MSPD | AR_VSD | AR "
            "| median te mm | median re ° | s/scene | misses | picks correct | invalid | scenes ok/no pose/err/timeout |\n"
            + "|---" * 18 + "|")
    rows, nan = [], float("nan")  # summaries written before the all-instance figures lack them
    for v, s in summary["variants"].items():
        sc = s.get("scenes", {})
        for o, r in s["objects"].items():
            # Picks are what single-pose estimators make (they have misses); summaries before precision lack it.
            picks = f"{r['precision']:.3f}" if "misses" in s and "precision" in r else "-"
            rows.append(f"| {v} | {o} | {r['top1']:.3f} | {r['total']:.3f} | {r['total_greedy']:.3f} | "
                        f"{r.get('total_all', nan):.3f} | {r.get('total_greedy_all', nan):.3f} | "
                        f"{r['ar_mssd']:.3f} | {r.get('ar_mspd', nan):.3f} | {r.get('ar_vsd', nan):.3f} | "
                        f"{r.get('ar', nan):.3f} | {r['median_te']:.1f} | {r['median_re']:.1f} | "
                        f"{s.get('seconds_per_scene', nan):.2f} | {s.get('misses', {}).get(o, '-')} | {picks} | "
                        f"{r.get('invalid', '-')} | "
                        f"{'/'.join(str(sc.get(k, '-')) for k in SCENE_STATUSES)} |")
    counted = "; ".join(f"{o} {r['instances']} of {r.get('instances_all', '?')}"
                        for o, r in next(iter(summary["variants"].values()), {"objects": {}})["objects"].items())
    note = (f"\nCorrect: te < {op['tau_trans_mm']:g} mm and re < {op['tau_rot_deg']:g}° (symmetry-aware). "
            f"Total recall over the instances with visib_fract ≥ {op['min_visib']:g} ({counted}), and over "
            "all instances (the thesis' denominator). Hungarian: the thesis' assignment of poses to "
            "instances (minimum total cost); greedy: BOP's, by decreasing score. Misses: pick-and-remove "
            "calls that returned no pose (single-pose estimators); picks correct: the share of their poses "
            "that are correct for the instance assigned. Invalid: hypotheses set aside, not scored "
            "(NaN, not a rotation, or an unreadable results row). AR_*: BOP 2019's average recalls "
            "(bop_toolkit's eval_bop19_pose: MSSD and MSPD on the mesh vertices, VSD with delta "
            f"{summary.get('vsd_delta_mm', VSD_DELTA):g} mm), "
            "AR their mean.\n")
    first = [f"{v} {o} {r['top1_first_pose']:.3f}" for v, s in summary["variants"].items()
             for o, r in s["objects"].items() if "top1_first_pose" in r]
    if first:
        note += ("Top-1 is the thesis': the answer on the whole scene, a miss when the first pick-and-remove call "
                 "returns no pose; the first pose found instead (reported as top-1 before): " + "; ".join(first) + ".\n")
    pooled = [f"{v} AR {s['bop19']['ar']:.3f} (VSD {s['bop19']['ar_vsd']:.3f}, MSSD {s['bop19']['ar_mssd']:.3f}, "
              f"MSPD {s['bop19']['ar_mspd']:.3f})" for v, s in summary["variants"].items() if "bop19" in s]
    if pooled and len(next(iter(summary["variants"].values()))["objects"]) > 1:
        note += "BOP 2019 over all parts, as bop_toolkit pools them: " + "; ".join(pooled) + ".\n"
    return "\n".join([head, *rows]) + "\n" + note + interval_table(summary)


# The terminal's table: the headline columns, fitting this many characters (summary.md has every column).
COMPACT_WIDTH = 100


def compact_table(summary, full=None):
    """The headline figures per variant and part, each line at most :data:`COMPACT_WIDTH` characters.

    ``full``: the path of ``summary.md``, named under the table. Long names are cut to fit.
    """
    nan = float("nan")
    lines = ["| estimator | part | top-1 | total, 95 % CI | greedy | AR, 95 % CI | te mm | re ° | s/scene |",
             "|---|---|---|---|---|---|---|---|---|"]
    for v, s in summary["variants"].items():
        for o, r in s["objects"].items():
            f = r.get("intervals")
            total = _ci(f, "total", 2) if f else f"{r['total']:.3f}"
            ar = _ci(f, "ar", 2) if f else f"{r.get('ar', nan):.3f}"
            tail = (f" | {r['top1']:.3f} | {total} | {r['total_greedy']:.3f} | {ar} | {r['median_te']:.1f} | "
                    f"{r['median_re']:.1f} | {s.get('seconds_per_scene', nan):.2f} |")
            over = len(f"| {v} | {o}{tail}") - COMPACT_WIDTH  # cut the part's name, then the estimator's
            part = o[:max(6, len(o) - max(over, 0))]
            name = v[:max(8, len(v) - max(over - (len(o) - len(part)), 0))]
            lines.append(f"| {name} | {part}{tail}")
    op = summary["operating_point"]
    lines.append(f"te < {op['tau_trans_mm']:g} mm, re < {op['tau_rot_deg']:g}°; total: Hungarian, visib ≥ "
                 f"{op['min_visib']:g}; CI: bootstrap over scenes.")
    lines.append(f"Every column and the legend: {full}" if full else "Every column: bench score ... --out DIR")
    return "\n".join(lines) + "\n"


def _ci(figures, key, digits=3):
    lo, hi = figures[f"{key}_ci"]
    return f"{figures[key]:.3f} ({lo:.{digits}f}–{hi:.{digits}f})"


def interval_table(summary):
    """Total recall and AR of each variant with their 95 % bootstrap intervals over scenes, and by split."""
    rows = [(v, s["intervals"], s.get("splits", {})) for v, s in summary["variants"].items() if "intervals" in s]
    if not rows:
        return ""
    splits = list(summary.get("splits", {}))
    head = ("| estimator | scenes | total recall, Hungarian (95 % CI) | AR (95 % CI) |"
            + "".join(f" {name.replace('_', '-')}: scenes | total (95 % CI) | AR (95 % CI) |" for name in splits))
    lines = ["", head, "|---" * (4 + 3 * len(splits)) + "|"]
    for v, f, by_split in rows:
        cells = [v, str(f["scenes"]), _ci(f, "total"), _ci(f, "ar")]
        for name in splits:
            g = by_split[name]
            cells += [str(g["scenes"]), _ci(g, "total"), _ci(g, "ar")]
        lines.append("| " + " | ".join(cells) + " |")
    note = ("\nIntervals: 95 % bootstrap over scenes (1000 resamples, seeded; evaluate.bootstrap), all parts "
            "pooled.")
    if splits:
        note += (f" Tuning: the scenes the parameters were tuned on ({len(summary['splits']['tuning'])}), "
                 "in-sample; held-out: the others.")
    return "\n".join(lines) + "\n" + note + "\n"


def invalid_note(summary):
    """One line counting the invalid hypotheses of a summary per variant, or None when there are none."""
    counts = {v: sum(r.get("invalid", 0) for r in s["objects"].values()) for v, s in summary["variants"].items()}
    bad = ", ".join(f"{v} {n}" for v, n in counts.items() if n)
    return f"invalid hypotheses set aside, not scored (NaN, not a rotation, unreadable row): {bad}" if bad else None


def write_summary(out_dir, summary):
    """``summary.json`` (curves included, full precision) and ``summary.md`` (the tables), in a folder made if missing."""
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    results.write_json(Path(out_dir) / "summary.json", summary)
    results.atomic_write_text(Path(out_dir) / "summary.md", summary_table(summary))
