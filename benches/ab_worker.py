"""One engine of an interleaved A/B benchmark (driven by ``benches/coupled_ab.py``).

Runs in the Python environment of the engine being timed (this checkout's ``.venv``
or a cached build of another commit, ``benches/against.py``), so it uses only API
that every compared commit has. Reads one JSON request per line on stdin and writes
one JSON reply per line on stdout:

- ``{"cmd": "build", "scene": {...}, "threads": 2}`` -> ``{"info": {...}, "dropped": [...]}``: a key
  that an older engine's schema does not know (added after it, e.g. ``fluid.particles_leaving``) is
  dropped and named in ``dropped``, so the caller can check that the scene it times is the same
- ``{"cmd": "step", "n": 5}`` -> ``{"steps": [{"wall": s, "dt": s, "cycles": n, "phases": {name: s}}, ...]}``
- ``{"cmd": "quit"}``
"""

from __future__ import annotations

import json
import sys
import time


def buildable(ifprs, data: dict):
    """The scene of ``data`` as this engine reads it, and the keys (``fluid.x = value``) it had to
    drop because its schema does not know them (the error names one key at a time)."""
    import copy
    import re

    data = copy.deepcopy(data)
    dropped = []
    for _ in range(32):
        try:
            return ifprs.Scene(data), dropped
        except ifprs.SceneError as e:
            m = re.search(r"unknown key '([\w.\[\]]+)'", str(e))
            if not m:
                raise
            # a dotted path whose parts may carry list indices: dem.walls[0].openings
            *parents, leaf = m.group(1).split(".")
            node = data
            for k in parents:
                node = node[k.split("[")[0]]
                for i in re.findall(r"\[(\d+)\]", k):
                    node = node[int(i)]
            dropped.append(f"{m.group(1)} = {node.pop(leaf)!r}")
    raise RuntimeError(f"scene still not readable after dropping {dropped}")


def main() -> None:
    import ifprs

    sim = None
    out = sys.stdout
    for line in sys.stdin:
        req = json.loads(line)
        if req["cmd"] == "build":
            scene, dropped = buildable(ifprs, req["scene"])
            sim = ifprs.Simulation(scene, threads=req["threads"])
            info = {k: v for k, v in sim.info().items() if isinstance(v, (int, float, str, list))}
            reply = {"info": info, "version": getattr(ifprs, "__version__", "?"), "dropped": dropped}
        elif req["cmd"] == "step":
            steps = []
            for _ in range(req["n"]):
                before = sim.phase_times()
                t0 = time.perf_counter()
                sim.step(1)
                wall = time.perf_counter() - t0
                after = sim.phase_times()
                r = sim.last_report
                steps.append(
                    {
                        "wall": wall,
                        "dt": r["dt_s"],
                        "cycles": r["pressure_cycles"],
                        "phases": {k: after[k] - before[k] for k in after},
                    }
                )
            reply = {"steps": steps}
        else:
            break
        out.write(json.dumps(reply) + "\n")
        out.flush()


if __name__ == "__main__":
    main()
