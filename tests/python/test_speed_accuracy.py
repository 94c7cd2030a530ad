"""The speed-against-accuracy study (docs/speed-vs-accuracy.md): its Pareto front, the data it
ships to ``ifprs info`` and the warnings built on that data."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

from ifprs import scenes
from ifprs.info import front_warnings, pareto_rules
from ifprs.studies.pareto import pareto

ROOT = Path(__file__).resolve().parents[2]


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(st.text("abcdef", min_size=1, max_size=3), st.tuples(st.floats(-10, 10), st.floats(0.01, 100)), min_size=1, max_size=12))
def test_the_front_holds_exactly_the_runs_no_cheaper_run_beats(points):
    err = {k: v[0] for k, v in points.items()}
    cost = {k: v[1] for k, v in points.items()}
    front = pareto(err, cost)
    for n in err:
        beaten = any(cost[m] < cost[n] and abs(err[m]) <= abs(err[n]) for m in err if m != n)
        if n in front:
            assert not beaten
        elif not any(cost[m] == cost[n] for m in err if m != n):
            assert beaten
    # the front's errors fall as its cost rises
    errs = [abs(err[n]) for n in front]
    assert errs == sorted(errs, reverse=True) and len(set(errs)) == len(errs)


RULES = {
    "dominated": [
        {"family": "hindered", "setting": "kernel", "value": "gaussian_exact", "suggested": "gaussian_polynomial", "cost_ratio": 1.4, "error_pct": 0.5, "suggested_error_pct": 0.4, "tolerance_pp": 0.25},
        {"family": "hindered", "setting": "youngs_modulus_pa", "value": 3e10, "suggested": 6e7, "cost_ratio": 3.0, "error_pct": 0.3, "suggested_error_pct": 0.4, "tolerance_pp": 0.25},
        {"family": "ifp", "setting": "pressure_tolerance", "value": 1e-6, "suggested": 1e-4, "cost_ratio": 1.3, "error_pct": 0.1, "suggested_error_pct": 0.2, "tolerance_pp": 0.4},
    ],
    "measured": [
        {"family": "hindered", "setting": "kernel", "values": ["gaussian_polynomial", "gaussian_exact"]},
        {"family": "hindered", "setting": "youngs_modulus_pa", "values": [6e7, 3e10]},
        {"family": "ifp", "setting": "pressure_tolerance", "values": [1e-6, 1e-4]},
    ],
}


def test_info_warns_about_a_dominated_setting_and_names_the_cheaper_one():
    def kernel_warnings(**kw):
        return [x for x in front_warnings(scenes.inclined_fall_pipe(angle_deg=60.0, n_particles=275, **kw), RULES) if "kernel" in x]

    w = kernel_warnings(kernel="gaussian_exact")
    assert len(w) == 1 and "coupling.kernel = 'gaussian_exact'" in w[0] and "'gaussian_polynomial'" in w[0] and "1.4x" in w[0]
    assert kernel_warnings() == []


def test_info_warns_about_a_stiffness_at_or_beyond_the_dominated_one_and_not_below_it():
    def warned(E):
        return [x for x in front_warnings(scenes.inclined_fall_pipe(angle_deg=60.0, n_particles=275, youngs_modulus_pa=E), RULES) if "youngs" in x]

    assert len(warned(3e10)) == 1 and len(warned(7e10)) == 1
    assert warned(1e10) == [] and warned(6e7) == []


def test_info_warns_about_a_dearer_base_setting_when_the_cheaper_variant_did_as_well():
    def warned(tol):
        sc = scenes.inclined_fall_pipe(angle_deg=60.0, n_particles=275).to_dict()
        sc["fluid"]["pressure_tolerance"] = tol
        return [x for x in front_warnings(sc, RULES) if "pressure_tolerance" in x]

    w = warned(1e-6)
    assert len(w) == 1 and "0.0001" in w[0] and "1.3x" in w[0]
    assert len(warned(1e-7)) == 1 and warned(1e-5) == [] and warned(1e-4) == []


def test_info_gives_no_advice_where_another_family_found_the_setting_worth_its_cost():
    rules = json.loads(json.dumps(RULES))
    rules["measured"].append({"family": "ifp", "setting": "kernel", "values": ["gaussian_polynomial", "gaussian_exact"]})
    assert [x for x in front_warnings(scenes.inclined_fall_pipe(angle_deg=60.0, n_particles=275, kernel="gaussian_exact"), rules) if "kernel" in x] == []


def test_the_shipped_front_data_is_what_the_study_record_gives():
    """ifprs/data/pareto.json is written by scripts/speed_accuracy.py from its record, never by hand."""
    assert (ROOT / "studies" / "results" / "speed-accuracy" / "record.json").exists()
    run = subprocess.run([sys.executable, str(ROOT / "scripts" / "speed_accuracy.py"), "--check-data"], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    assert pareto_rules()["dominated"], "the shipped data holds no dominated setting"


def test_a_family_advises_only_scenes_of_a_similar_grid_resolution():
    """Kernel and stiffness findings depend on how many cells a particle spans: a rule
    measured at d_p / dx = 0.5 says nothing about a scene at 1.87."""
    rules = json.loads(json.dumps(RULES))
    for r in rules["dominated"] + rules["measured"]:
        r["dp_over_dx"] = 0.5
    sc = scenes.inclined_fall_pipe(angle_deg=60.0, n_particles=275, kernel="gaussian_exact")
    assert [x for x in front_warnings(sc, rules, dp_over_dx=0.6) if "kernel" in x]
    assert [x for x in front_warnings(sc, rules, dp_over_dx=1.87) if "kernel" in x] == []


def test_info_never_suggests_fewer_collision_steps_than_the_stability_map_needs():
    from ifprs import stability

    need = stability.min_collision_steps(0.5, "hertz")
    rules = {
        "dominated": [{"family": "hindered", "setting": "collision_steps", "value": 20, "suggested": s, "cost_ratio": 1.3, "error_pct": 2.0, "suggested_error_pct": 2.0, "tolerance_pp": 0.25} for s in (need - 2, need)],
        "measured": [{"family": "hindered", "setting": "collision_steps", "values": [20, s]} for s in (need - 2, need)],
    }
    w = [x for x in front_warnings(scenes.inclined_fall_pipe(angle_deg=60.0, n_particles=275), rules) if "collision" in x]
    assert len(w) == 1 and f"= {need} gave" in w[0]
