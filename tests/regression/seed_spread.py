"""Seed-to-seed spread of the seeded dumbbell regression cases (a statistical check, not a test).

A change of the random stream (not of the physics) moves a seeded case's numbers by its
statistical error only.  This script runs each seeded dumbbell case of :mod:`regression.cases`
with seeds ``seed + 1000 k`` (k = 1..K), each in a fresh process on the stored meshes, with the
fem_flag importable from the working directory, and prints per observable the mean, the standard
deviation of one run and the standard error of the mean over the seeds as JSON::

    cd <checkout> && python <this file> --seeds 5 > spread.json      # from the checkout to measure

Comparing two such files (old and new code) and the baseline's single-seed values against them
decides whether a re-recorded baseline agrees with the old one within the statistical error.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).parent
SEEDED = ("helix-hookean", "helix-fene", "spheroid-hookean")
KEYS = ("U_over_U0", "N_over_N0", "U_over_U0_cv", "N_over_N0_cv")


def _one(name: str, seed: int, meshes: Path) -> dict:
    code = ("import json, math; from pathlib import Path; from regression import cases as C\n"
            "from fem_flag import run\n"
            f"src, over, slow = C.CASES[{name!r}]; over = json.loads(json.dumps(over))\n"
            f"over['polymer']['seed'] = {seed}; C.CASES[{name!r}] = (src, over, slow); sc = C.scene_for({name!r})\n"
            f"res = run(sc, cache_dir=Path({str(meshes)!r}))\n"
            "print('@@' + json.dumps({k: v for k, v in C._flatten(res.observables).items() if math.isfinite(v)}))")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(HERE.parent), os.environ.get("PYTHONPATH", "")]))
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    if done.returncode:
        raise RuntimeError(done.stderr[-2000:])
    return json.loads([ln for ln in done.stdout.splitlines() if ln.startswith("@@")][-1][2:])


def main(argv: list[str]) -> None:
    import numpy as np

    sys.path.insert(0, str(HERE.parent))
    from regression.cases import unpack_meshes

    k = int(argv[argv.index("--seeds") + 1]) if "--seeds" in argv else 5
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        meshes = unpack_meshes(Path(tmp))
        for name in SEEDED:
            runs = [_one(name, 1000 * (j + 1) + 1, meshes) for j in range(k)]
            out[name] = {}
            for key in KEYS:
                if key in runs[0]:
                    v = np.array([r[key] for r in runs])
                    out[name][key] = {"mean": float(v.mean()), "sd": float(v.std(ddof=1)),
                                      "se": float(v.std(ddof=1) / np.sqrt(k)), "values": v.tolist()}
            print(name, json.dumps(out[name]), file=sys.stderr, flush=True)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main(sys.argv[1:])
