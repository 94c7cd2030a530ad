"""Error against cost within a family of settings (the speed-against-accuracy study,
``scripts/speed_accuracy.py``, docs/speed-vs-accuracy.md).

A family is a base setting and variants that change one setting each; a run's error
is against an independent reference or against the family's finest run, its cost the
CPU time of the run. A variant is on the Pareto front when no cheaper run of its
family has a smaller error; a setting is dominated when another gives the same
accuracy (within the larger of a fixed tolerance and the family's run-to-run noise
floor, the difference between two seeds of the base) for clearly less cost. The
dominated settings are what ``ifprs info`` warns about (``ifprs/data/pareto.json``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

# A run "has the same accuracy" as a cheaper one when its error is not smaller by
# more than this many percentage points (or the family's noise floor, if larger).
SAME_ACCURACY_PP = 0.25
# ... and it is "dominated" when it costs at least this factor more,
DOMINATED_COST = 1.2
# or this factor where both runs do the same load-free work (cell-steps and particle
# sub-steps within 5 %): CPU times of equal-work runs on this shared host differed by up to
# 1.34x (settling: base 13.0 s, the other kernels and gammas 9.7-11.4 s; IFP: seed 1 222 s,
# seed 2 176 s), so a smaller saving that changes no count is not shown by one run.
DOMINATED_COST_EQUAL_WORK = 1.5


@dataclass
class Family:
    name: str
    title: str
    base: dict
    variants: dict  # name -> overrides of base
    run: Callable[[dict], dict]  # settings -> {"value", "error_pct" (None: against the finest), "cpu_s", ...}
    quantity: str
    reference: str
    dp_over_dx: float = 1.0  # d_p / dx of the base: ifprs info applies the family's findings near it
    reference_variant: str | None = None  # the finest run, when the reference is not independent
    noise_variant: str | None = None  # a second seed
    # settings whose effect does not depend on the scene (ifprs info may warn on them)
    # settings ifprs info may warn on in other scenes of a similar d_p / dx
    transferable: tuple = ("kernel", "youngs_modulus_pa", "collision_steps", "pressure_tolerance")
    notes: list = field(default_factory=list)


# ---------------------------------------------------------------- analysis


def errors(fam: Family, rows: dict) -> dict:
    """Signed error [%] per variant (against the finest run where the reference is not independent)."""
    out = {}
    ref = rows.get(fam.reference_variant, {}).get("value") if fam.reference_variant else None
    for name, r in rows.items():
        if r.get("status") != "ok":
            continue
        if r.get("error_pct") is not None:
            out[name] = r["error_pct"]
        elif ref is not None:
            out[name] = 100 * (r["value"] - ref) / ref
    return out


def base_cpu(fam: Family, rows: dict) -> float:
    """CPU time of the base setting: the mean of the base run and the second-seed run
    (the same setting), where there is one."""
    runs = [rows[n]["cpu_s"] for n in (next(iter(fam.variants)), fam.noise_variant) if n and rows.get(n, {}).get("status") == "ok"]
    return sum(runs) / len(runs)


def noise_floor(fam: Family, rows: dict, err: dict) -> float:
    if fam.noise_variant and fam.noise_variant in err:
        return abs(err[fam.noise_variant] - err[next(iter(fam.variants))])
    return 0.0


def pareto(err: dict, cost: dict, exclude=()) -> list:
    """Names on the front: sorted by cost, each with a smaller |error| than every cheaper one."""
    names = sorted((n for n in err if n not in exclude), key=lambda n: cost[n])
    front, best = [], math.inf
    for n in names:
        if abs(err[n]) < best:
            front.append(n)
            best = abs(err[n])
    return front




def dominated(fam: Family, rows: dict, err: dict) -> list:
    """Pairs (base, one-setting variant) of a transferable setting where one run costs
    DOMINATED_COST x the other or more without being more accurate than it by more than
    the tolerance: the dearer setting is dominated by the cheaper one."""
    base = next(iter(fam.variants))
    if base not in err:
        return []
    tol = max(SAME_ACCURACY_PP, noise_floor(fam, rows, err))
    base_cost = base_cpu(fam, rows)
    out = []
    for name, over in fam.variants.items():
        if name == base or name not in err or len(over) != 1:
            continue
        (k, v), = over.items()
        if k not in fam.transferable:
            continue
        pair = {"base": (fam.base[k], err[base], base_cost), "variant": (v, err[name], rows[name]["cpu_s"])}
        dear, cheap = ("variant", "base") if pair["variant"][2] >= pair["base"][2] else ("base", "variant")
        (dv, de, dc), (cv, ce, cc) = pair[dear], pair[cheap]
        same_work = all(abs(rows[name][c] / rows[base][c] - 1.0) <= 0.05 for c in ("cell_steps", "particle_substeps") if rows[base][c])
        need = DOMINATED_COST_EQUAL_WORK if same_work else DOMINATED_COST
        if dc / cc >= need and abs(de) >= abs(ce) - tol:
            out.append(
                {
                    "family": fam.name,
                    "setting": k,
                    "dp_over_dx": round(fam.dp_over_dx, 3),
                    "value": dv,
                    "suggested": cv,
                    "cost_ratio": round(dc / cc, 3),
                    "error_pct": round(de, 3),
                    "suggested_error_pct": round(ce, 3),
                    "tolerance_pp": round(tol, 3),
                }
            )
    return out
