"""The paired student's metrics against training minutes, drawn from the table in
docs/eval/paired_student.md (the `ground_ablation.py` rows quoted there), so the picture and
the table cannot disagree.

    python benchmarks/plot_paired_student.py   # -> docs/eval/paired_student_curve.png

Rows whose name says "not adopted" branch off the line (drawn as grey points); the others are
the adopted student's stages, in the order of their training minutes.
"""
from __future__ import annotations

import re
import sys
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "eval" / "paired_student.md"


def table_rows(text: str) -> list[dict]:
    """| name | min | raw: paired / SRA / CRA / FMD | grounded: ... | toe / hand | jerk | -> dicts."""
    rows = []
    for line in text.splitlines():
        cells = [c.strip().strip("*") for c in line.strip().strip("|").split("|")]
        if len(cells) != 6 or not re.fullmatch(r"[0-9.]+", cells[1]) or any(c.count(" / ") != 3 for c in cells[2:4]):
            continue
        raw, gnd = ([float(v) for v in c.split(" / ")] for c in cells[2:4])
        rows.append({"name": cells[0], "min": float(cells[1]), "raw": raw, "grounded": gnd,
                     "branch": "not adopted" in cells[0]})
    return rows


def main() -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = table_rows(DOC.read_text())
    if not rows:
        raise SystemExit(f"no metric rows found in {DOC}")
    line = sorted((r for r in rows if not r["branch"]), key=lambda r: r["min"])
    side = [r for r in rows if r["branch"]]
    fig, ax = plt.subplots(1, 3, figsize=(15, 4), layout="constrained")
    panels = ((0, [(0, "paired")], "paired error (24 cases; target 0.85, a real second take 0.557)"),
              (1, [(1, "SRA"), (2, "CRA")], "CRA / SRA % (64 pairs)"),
              (2, [(3, "FMD")], "FMD (64 pairs; identity 14.55)"))
    for k, series, title in panels:
        a = ax[k]
        for i, label in series:
            for mode, ls in (("raw", "--"), ("grounded", "-")):
                a.plot([r["min"] for r in line], [r[mode][i] for r in line], ls, marker="o",
                       label=f"{label} {mode}" if len(series) > 1 else mode)
                a.plot([r["min"] for r in side], [r[mode][i] for r in side], "x", color="0.5")
        if k == 0:
            a.axhline(0.85, color="0.5", lw=0.8)
            a.axhline(0.557, color="tab:green", lw=0.8)
        a.set_title(title, fontsize=10)
        a.set_xlabel("training minutes after the stages 1-2 student (1 thread); x = not adopted", fontsize=8)
        a.legend(fontsize=7)
    out = DOC.with_name("paired_student_curve.png")
    fig.savefig(out, dpi=80)
    print(f"wrote {out} ({len(line)} stages, {len(side)} not adopted)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
