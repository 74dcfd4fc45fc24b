"""`jellywarp report coupling`: the near-body coupling against known answers, each case at
several grids (jellywarp.reports.coupling_cases): the error against the grid and the run time,
the observed order (fitted over the grids so far), a verdict against the case's tolerance;
a table, coupling.csv and coupling.png (error against h and against run time, log-log)."""

import math
import sys
from pathlib import Path

import numpy as np

from jellywarp.reports import coupling_cases as C
from jellywarp.reports.common import write_csv

SCENES = Path(__file__).resolve().parents[2] / "scenes"

# case: (grids of the full study, grids of --quick, the tolerance's text)
STUDY = {
    "added_mass": ((50, 70, 100, 140, 200), (25, 50),
                   "order >= 1.5 (fitted over the grids), the finest grid the closest"),
    "added_mass_penalized": ((50, 70, 100, 140, 200), (25, 50),
                             "order >= 1.5 (fitted over the grids), the finest grid the closest"),
    "added_mass_neumann": ((50, 70, 100, 140, 200), (25, 50),
                           "order >= 1.5 (fitted over the grids), the finest grid the closest"),
    "added_mass_fit": ((50, 70, 100, 140, 200), (25, 50),
                       "order >= 1.5 (fitted over the grids), the finest grid the closest"),
    "momentum_cylinder": ((50, 100), (25,), "drift <= 1% of the peak momentum"),
    "momentum_cylinder_penalized": ((50, 100), (25,), "drift <= 1% of the peak momentum"),
    "momentum_bell": ((50, 75), (25,), "drift <= 1% of the peak momentum (5 cycles)"),
    "divergence": (("aurelia_small", "aurelia"), ("aurelia_small",),
                   "max|div u**| h / U <= 0.02"),
    "divergence_cylinder": ((50, 100), (25,), "max|div u**| h / U <= 0.02"),
    "divergence_cylinder_penalized": ((50, 100), (25,), "max|div u**| h / U <= 0.02"),
    "archimedes": ((25, 32, 40), (10,), "within 0.5% at every grid of 25 or more per D"),
    "archimedes_linear": ((25, 32, 40), (10,), "within 0.5% at every grid of 25 or more per D"),
    "archimedes_neumann": ((25, 32, 40), (10,), "within 0.5% at every grid of 25 or more per D"),
    "archimedes_fit": ((25, 32, 40), (10,), "within 0.5% at every grid of 25 or more per D"),
    "coasting": ((0.1, 0.025, 0.00625), (0.1, 0.05), "V(2 s) / V1 within 2% whatever dt"),
    "coasting_penalized": ((0.1, 0.025, 0.00625), (0.1, 0.05),
                           "V(2 s) / V1 within 2% whatever dt"),
    "coasting_penalized_increment": ((0.1, 0.025, 0.00625), (0.1, 0.05),
                                     "V(2 s) / V1 within 2% whatever dt"),
    "coasting_closed_pairs": ((0.1, 0.025, 0.00625), (0.1, 0.05),
                              "V(2 s) / V1 within 2% whatever dt"),
    "momentum_cylinder_closed_pairs": ((50, 100), (25,), "drift <= 1% of the peak momentum"),
    "divergence_cylinder_closed_pairs": ((50, 100), (25,), "max|div u**| h / U <= 0.02"),
    "oscillating_closed_pairs": ((8, 12, 16), (4,),
                                 "C_d and C_i within 3% on the two finest grids"),
    "towed_re20_closed_pairs": ((8, 12, 16), (4,), "C_d within 3% on the two finest grids"),
    "towed_re40_closed_pairs": ((8, 12, 16), (4,), "C_d within 3% on the two finest grids"),
    "oscillating": ((8, 12, 16), (4,), "C_d and C_i within 3% on the two finest grids"),
    "towed_re20": ((8, 12, 16), (4,), "C_d within 3% on the two finest grids"),
    "towed_re40": ((8, 12, 16), (4,), "C_d within 3% on the two finest grids"),
    "oscillating_pairs": ((8, 12, 16), (4,), "C_d and C_i within 3% on the two finest grids"),
    "towed_re20_pairs": ((8, 12, 16), (4,), "C_d within 3% on the two finest grids"),
    "towed_re40_pairs": ((8, 12, 16), (4,), "C_d within 3% on the two finest grids"),
    "coasting_closed_extrapolated": ((0.1, 0.025, 0.00625), (0.1, 0.05),
                                     "V(2 s) / V1 within 2% whatever dt"),
    "momentum_cylinder_closed_extrapolated": ((50, 100), (25,),
                                              "drift <= 1% of the peak momentum"),
    "oscillating_closed_extrapolated": ((8, 12, 16, 24, 32), (4,),
                                        "C_d and C_i within 3% on the two finest grids"),
    "towed_re20_closed_extrapolated": ((8, 12, 16), (4,),
                                       "C_d within 3% on the two finest grids"),
    "towed_re40_closed_extrapolated": ((8, 12, 16), (4,),
                                       "C_d within 3% on the two finest grids"),
    "oscillating_extrapolated": ((8, 12, 16), (4,),
                                 "C_d and C_i within 3% on the two finest grids"),
    "towed_re20_extrapolated": ((8, 12, 16), (4,), "C_d within 3% on the two finest grids"),
    "towed_re40_extrapolated": ((8, 12, 16), (4,), "C_d within 3% on the two finest grids"),
    "added_mass_sbp": ((50, 70, 100, 140, 200), (25, 50),
                       "order >= 1.5 (fitted over the grids), the finest grid the closest"),
    "archimedes_sbp": ((25, 32, 40), (10,), "within 0.5% at every grid of 25 or more per D"),
    "coasting_sbp": ((0.1, 0.025, 0.00625), (0.1, 0.05), "V(2 s) / V1 within 2% whatever dt"),
    "divergence_cylinder_sbp": ((50, 100), (25,), "max|div u**| h / U <= 0.02"),
    "momentum_cylinder_sbp": ((50, 100), (25,), "drift <= 1% of the peak momentum"),
    "momentum_bell_sbp": ((50, 75), (25,), "drift <= 1% of the peak momentum (5 cycles)"),
    "oscillating_sbp": ((8, 12, 16, 24, 32), (4,),
                        "C_d and C_i within 3% on the two finest grids"),
    "towed_re20_sbp": ((8, 12, 16), (4,), "C_d within 3% on the two finest grids"),
    "towed_re40_sbp": ((8, 12, 16), (4,), "C_d within 3% on the two finest grids"),
}


def observed_order(h, error) -> float:
    """The order p of |error| = c h^p fitted by least squares over all grids (NaN for fewer
    than two, or where an error is zero): a pairwise order would take a lucky pair of grids
    for convergence where the error scatters."""
    e = np.abs(np.asarray(error, dtype=np.float64))
    if len(e) < 2 or not np.all(e > 0):
        return math.nan
    return float(np.polyfit(np.log(np.asarray(h, dtype=np.float64)), np.log(e), 1)[0])


def verdict(case: str, rows: list) -> bool:
    """Whether the case's rows meet its tolerance (STUDY's text)."""
    if case.startswith("added_mass"):
        errors = [abs(r["error"]) for r in rows]
        return len(rows) > 1 and rows[-1]["order"] >= 1.5 and errors[-1] == min(errors)
    if case.startswith("momentum"):
        return all(r["error"] <= 0.01 for r in rows)
    if case.startswith("divergence"):
        return all(r["error"] <= 0.02 for r in rows)
    if case.startswith("coasting"):
        return all(abs(r["error"]) <= 0.02 for r in rows)
    if case.startswith("archimedes"):
        fine = [r for r in rows if r["per_diameter"] >= 25]
        return bool(fine) and all(abs(r["error"]) <= 0.005 for r in fine)
    if case.startswith(("oscillating", "towed_re")):
        return len(rows) > 1 and all(abs(r["error"]) <= 0.03 for r in rows[-2:])
    raise ValueError(case)


# a case's name ending in one of these runs its base case with these scene keys (the first
# suffix that matches)
VARIANTS = {"_closed_pairs": ["method.wall_gradient=closed", "method.remap=mls2_increment",
                              "method.wall_viscosity=pairs"],
            "_closed_extrapolated": ["method.wall_gradient=closed",
                                     "method.remap=mls2_increment",
                                     "method.wall_viscosity=extrapolated"],
            "_penalized_increment": ["method.coupling=penalization",
                                     "method.remap=mls2_increment"],
            "_penalized": ["method.coupling=penalization"],
            "_linear": ["method.wall_interpolation=linear"],
            "_neumann": ["method.wall_interpolation=neumann"],
            "_fit": ["method.pressure_rows=fit"],
            "_sbp": ["method.pressure_rows=sbp", "method.inactive_band=0.01",
                     "method.remap=mls2_increment", "method.wall_viscosity=extrapolated"],
            "_pairs": ["method.wall_viscosity=pairs"],
            "_extrapolated": ["method.wall_viscosity=extrapolated"]}


def run_case(case: str, grid, device: str, extra=()) -> dict:
    """One grid of a case: its function in coupling_cases, with the scene keys of the
    variant its name ends in (VARIANTS), then ``extra`` (KEY=VALUE, the command's --set)."""
    base, sets = case, []
    for suffix, keys in VARIANTS.items():
        if case.endswith(suffix):
            base, sets = case.removesuffix(suffix), keys
            break
    sets = [*sets, *extra]
    if base.startswith("towed_re"):
        return C.towed(SCENES, grid, int(base.removeprefix("towed_re")), device=device,
                       sets=sets)
    return getattr(C, base)(SCENES, grid, device=device, sets=sets)


def coupling_report(args) -> int:
    cases = list(STUDY) if args.cases == "all" else args.cases.split(",")
    unknown = [c for c in cases if c not in STUDY]
    if unknown:
        print(f"report coupling: unknown case(s) {', '.join(unknown)}; known: "
              f"{', '.join(STUDY)}", file=sys.stderr)
        return 2
    extra = list(args.overrides)   # a bad key fails the first case's scene
    print(f"report coupling on {args.device}{' (quick)' if args.quick else ''}"
          + (f", every case with {' '.join(extra)}" if extra else ""))
    print(f"{'case':<26} {'per D':>6} {'h mm':>6} {'value':>12} {'reference':>12} "
          f"{'error':>10} {'order':>6} {'s':>7}")
    all_rows, verdicts = [], {}
    for case in cases:
        full, quick, tolerance = STUDY[case]
        rows = []
        for grid in (quick if args.quick else full):
            rows.append(run_case(case, grid, args.device, extra))
            rows[-1]["sets"] = " ".join(extra)
            if case != "divergence":
                rows[-1]["case"] = case
            if case.startswith("coasting"):   # the known answer: the first row's value
                rows[-1]["reference"] = rows[0]["value"]
                rows[-1]["error"] = rows[-1]["value"] / rows[0]["value"] - 1
            rows[-1]["order"] = math.nan if case.startswith(
                ("divergence", "coasting", "archimedes")) else observed_order(
                [r["h_mm"] for r in rows], [r["error"] for r in rows])
            r = rows[-1]
            print(f"{r['case']:<26} {r['per_diameter']:>6.1f} {r['h_mm']:>6.2f} "
                  f"{r['value']:>12.5g} {r['reference']:>12.5g} {r['error']:>+10.2e} "
                  f"{r['order']:>6.2f} {r['seconds']:>7.1f}", flush=True)
        if args.quick:   # the coarse grids cannot meet a tolerance set for the study's
            verdicts[case], word = True, "not judged (--quick)"
        else:
            verdicts[case] = verdict(case, rows)
            word = "PASS" if verdicts[case] else "MISSED"
        print(f"  -> {case}: {tolerance}: {word}")
        for r in rows:
            r.update(tolerance=tolerance, passed=word)
        all_rows += rows
    out = Path(args.out)   # made only once the cases ran
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "coupling.csv", all_rows,
              fieldnames=sorted({k for r in all_rows for k in r}, key=_column_order))
    _plot(all_rows, out / "coupling.png")
    print(f"wrote {out / 'coupling.csv'} and {out / 'coupling.png'}")
    return 0 if all(verdicts.values()) else 1


def _column_order(key: str):
    first = ["case", "per_diameter", "h_mm", "value", "reference", "error", "order", "seconds",
             "unit", "tolerance", "passed"]
    return (first.index(key), key) if key in first else (len(first), key)


def _plot(rows: list, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    for case in dict.fromkeys(r["case"] for r in rows):
        mine = [r for r in rows if r["case"] == case]
        e = np.abs([r["error"] for r in mine]) + 1e-16
        a.loglog([r["h_mm"] for r in mine], e, "o-", label=case)
        b.loglog([max(r["seconds"], 1e-3) for r in mine], e, "o-", label=case)
    a.set_xlabel("h [mm]")
    b.set_xlabel("run time [s]")
    for ax in (a, b):
        ax.set_ylabel("|error| (relative, or its measure)")
        ax.grid(True, which="both", alpha=0.3)
    a.legend(fontsize=7)
    fig.suptitle("report coupling: the near-body coupling against known answers")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
