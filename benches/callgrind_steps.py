"""Six coupled steps of the thesis scene on one thread, for instruction counts with callgrind.

    valgrind --tool=callgrind --toggle-collect='*CoupledSystem::step*' .venv/bin/python benches/callgrind_steps.py
    callgrind_annotate --inclusive=yes callgrind.out.<pid> | grep ifprs_

(the counts of docs/benchmarks.md, "Speed work (issue 17)": instructions are repeatable where wall time on a shared
host is not; construction is excluded by the toggle).
"""

import ifprs
from ifprs import scenes

sim = ifprs.Simulation(scenes.inclined_fall_pipe(angle_deg=60, n_particles=550, tank_above_m=0.12), threads=1)
sim.step(3)
sim.step(3)
