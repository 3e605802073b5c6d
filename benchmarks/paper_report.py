"""Tables 1-3 and the PSNR-against-time plot of benchmarks/paper_tables.py, from its result rows.

A row is one (region, system) cell: ``psnr``, ``ssim``, ``lpips``, ``train_s``, ``steps``,
``curve`` (``[(train seconds, PSNR, ...)]``, for ours the binary PSNR first), optionally
``depth_rmse_m`` and ``continuous_psnr``; time-to-quality rows carry ``ladder`` instead; or
``error`` (the system could not run; the tables say why). Pure formatting, no training: tests
build tables from small rows.
"""

from __future__ import annotations

import math
from pathlib import Path

NAMES = {
    "vanilla-nerf": "NeRF (nerfstudio `vanilla-nerf`)",
    "nerfacto": "nerfacto (nerfstudio)",
    "ours-depth": "ours, sensor depth",
    "ours-nodepth": "ours, no depth",
    "ours-sfm": "ours, SfM sparse depth (photos only)",
}
ORDER = list(NAMES)
# The paper's ScanNet numbers (other data: for reference only). Its method trains with depth maps.
PAPER = {"vanilla-nerf": (29.51, 0.914, 0.342), "ours-depth": (31.68, 0.956, 0.194)}
BASELINE = "vanilla-nerf"


def _fmt(v, nd=2):
    return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{nd}f}"


def _mean(rows: list[dict], key: str):
    vals = [r[key] for r in rows if key in r]
    return sum(vals) / len(vals) if vals and len(vals) == len(rows) else None


def _by(rows: list[dict]) -> dict:
    return {(r["region"], r["system"]): r for r in rows}


def markdown(rows: list[dict], machine: str, minutes: float, downscale: int, figure: Path | None = None) -> str:
    """The section: protocol, Table 1 (means), Table 2 (per region), Table 3 (time), the plot."""
    regions = sorted({r["region"] for r in rows})
    systems = [s for s in ORDER if any(r["system"] == s for r in rows)]
    by = _by(rows)
    budgets = sorted({r.get("minutes") for r in rows if r.get("minutes") is not None})
    out = [
        f"Machine: {machine}. Command: `.venv/bin/python benchmarks/paper_tables.py` (fixed seed; also in "
        "`make bench`). Protocol: the paper's (10 images of a local region, 3 held out, depth maps as extra "
        "supervision) on the data we have — three regions of 10 consecutive shared frames of the 7-Scenes "
        "redkitchen RGB-D sequence (`../shared/datasets/7scenes_redkitchen_tsdf_fusion`; regions and held-out "
        f"positions fixed in `benchmarks/paper_data.py`), at {640 // downscale}×{480 // downscale} instead of the "
        f"paper's 484×648 (the nearest this CPU affords: the peers render 250 (NeRF) to ~1,000 (nerfacto) "
        "rays/s here), every system trained "
        f"for the same {'/'.join(f'{b:g}' for b in budgets)} wall-clock minutes on this CPU (training iterations only) "
        "and scored with heritage-nerf's metric code on the same pixels (LPIPS-Alex). Ours is the shipped binary "
        "model, `fast` preset, kind room. The peers run from nerfstudio 1.1.5 in their own virtual environment "
        "(`benchmarks/peers/`), 1024 rays per batch, torch backend. **The paper's numbers are on ScanNet "
        "scenes at 484×648 after full GPU training: other data and another budget — given for reference, not "
        "as a like-for-like comparison.**", "",
        "**Table 1** — mean over the three regions (held-out views).", "",
        "| method | PSNR ↑ | SSIM ↑ | LPIPS ↓ | train time | paper (ScanNet): PSNR / SSIM / LPIPS |",
        "|---|---|---|---|---|---|",
    ]
    for s in systems:
        rs = [by[(g, s)] for g in regions if (g, s) in by]
        ok = [r for r in rs if "error" not in r]
        paper = " / ".join(f"{v:g}" for v in PAPER[s]) if s in PAPER else "–"
        if not ok:
            why = next((r["error"] for r in rs if "error" in r), "not run")
            out.append(f"| {NAMES[s]} | not run: {why} | | | | {paper} |")
            continue
        note = "" if len(ok) == len(regions) else f" ({len(ok)} of {len(regions)} regions)"
        t = _mean(ok, "train_s")
        out.append(f"| {NAMES[s]}{note} | {_fmt(_mean(ok, 'psnr'))} | {_fmt(_mean(ok, 'ssim'), 3)} | "
                   f"{_fmt(_mean(ok, 'lpips'), 3)} | {_fmt(t / 60 if t else None, 1)} min | {paper} |")
    out += ["", "**Table 2** — per region.", "",
            "| region | method | PSNR | SSIM | LPIPS | continuous PSNR | depth RMSE (m) | steps | peak mem |",
            "|---|---|---|---|---|---|---|---|---|"]
    for g in regions:
        for s in systems:
            r = by.get((g, s))
            if r is None:
                continue
            if "error" in r:
                out.append(f"| {g} | {NAMES[s]} | not run: {r['error']} | | | | | | |")
                continue
            out.append(f"| {g} | {NAMES[s]} | {_fmt(r['psnr'])} | {_fmt(r['ssim'], 3)} | {_fmt(r['lpips'], 3)} | "
                       f"{_fmt(r.get('continuous_psnr'))} | {_fmt(r.get('depth_rmse_m'), 3)} | {r['steps']} | "
                       f"{_fmt(r.get('peak_gb'), 1)} GB |")
    out += ["", "**Table 3** — time to quality: the shortest training budget with which ours (sensor depth, "
            "binary model as shipped, the whole schedule run in that budget) reaches the final PSNR of the NeRF "
            "baseline, tried at 15, 30, 60 and 120 s, against the NeRF baseline's own training time. The paper "
            "reports about 20 % less time than NeRF (ratio ≈ 0.8).", "",
            "| region | NeRF final PSNR | NeRF time | ours reaches it in | its PSNR | ratio | ours at NeRF's budget |",
            "|---|---|---|---|---|---|---|"]
    for g in regions:
        base, ours, ttq = by.get((g, BASELINE)), by.get((g, "ours-depth")), by.get((g, "ours-ttq"))
        if not base or "error" in base:
            out.append(f"| {g} | – | – | – | – | – | needs the NeRF baseline's row |")
            continue
        at_budget = _fmt(ours["psnr"]) + " dB" if ours and "error" not in ours else "–"
        if not ttq or "error" in ttq:
            why = ttq["error"] if ttq else "not run"
            out.append(f"| {g} | {_fmt(base['psnr'])} | {base['train_s']:.0f} s | {why} | – | – | {at_budget} |")
            continue
        if ttq.get("reached_s") is None:
            tried = ", ".join(f"{b:g} s: {p:.2f}" for b, p, _ in ttq["ladder"])
            out.append(f"| {g} | {_fmt(base['psnr'])} | {base['train_s']:.0f} s | not within 120 s ({tried}) | – | – "
                       f"| {at_budget} |")
            continue
        b, p, t = ttq["ladder"][-1]
        out.append(f"| {g} | {_fmt(base['psnr'])} | {base['train_s']:.0f} s | {t:.0f} s | {p:.2f} | "
                   f"{t / base['train_s']:.2f} | {at_budget} |")
    if figure is not None:
        out += ["", f"![test PSNR against training time](figures/{figure.name})", "",
                "Held-out PSNR against training time on one region. Ours with sensor depth: the binary and the "
                "continuous model of snapshots taken every 10 s of one 3-minute run (its binary model trains "
                "only from the second stage on, so its early points are not what a shorter run ships: Table 3 "
                "times whole short runs instead); the other two of ours: their final models. Peers: renders "
                "during their runs (NeRF at half its budget, nerfacto at quarters) and at the end."]
    return "\n".join(out)


def plot(rows: list[dict], region: str, path: Path) -> Path | None:
    """PNG of test PSNR against training seconds for every system on ``region``."""
    curves = [(r["system"], r["curve"]) for r in rows
              if r.get("region") == region and "error" not in r and r.get("curve") and r["system"] in NAMES]
    if not curves:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=120)
    for system, curve in sorted(curves, key=lambda c: ORDER.index(c[0])):
        line, = ax.plot([c[0] for c in curve], [c[1] for c in curve], marker="o", ms=3,
                        label=NAMES[system] + (" (binary)" if system.startswith("ours") else ""))
        if system == "ours-depth" and len(curve) > 1 and len(curve[0]) > 2:
            ax.plot([c[0] for c in curve], [c[2] for c in curve], ls="--", color=line.get_color(),
                    label=NAMES[system] + " (continuous)")
    ax.set_xlabel("training time (s)")
    ax.set_ylabel("held-out PSNR (dB)")
    ax.set_title(f"7-Scenes redkitchen, region {region}: 7 views train, 3 held out")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)  # below: no curve hidden
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(path)
    return path
