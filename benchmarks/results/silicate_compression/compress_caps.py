"""Is a silicate compression static? Compress one seed at N = 256 under given caps to phi = 0.1-0.4,
recording P(phi), the kinetic energy per monomer over E_break and the contacts per monomer at each target,
then stretch the phi_init = 0.2 / 0.3 / 0.4 states (T19's pipeline from a state). Static means: halving
the caps changes none of these beyond the seed-to-seed scatter.

    python compress_caps.py BETA BETA_S C_V SEED OUT.json
"""
import json
import os
import sys
import tempfile
import time
import warnings

import numpy as np

from granular_fw.observe.virial import VirialStress
from granular_fw.protocol.pipeline import run_tensile, state_path, write_state
from granular_fw.protocol.scene import build_simulation
from granular_fw.protocol.stages import Compress, run_stages
from granular_fw.protocol.tensile import TensileConfig

beta, beta_s, cv = (None if a == "none" else float(a) for a in sys.argv[1:4])
seed, out_path = int(sys.argv[4]), sys.argv[5]
targets = (0.1, 0.2, 0.3, 0.4)
cfg = TensileConfig(n=256, phi_init=0.4, seed=seed, material="silicate", radius=0.6e-6,
                    max_speed_ratio=beta, spanning_speed_ratio=beta_s, compression_rate=cv)
vs = VirialStress(every=2000)
sim = build_simulation(cfg, [vs])
stage = Compress(targets=targets, rate=cv, max_speed_ratio=beta, spanning_speed_ratio=beta_s)
tmp = tempfile.mkdtemp(prefix="silcaps_")
out = {"beta": beta, "beta_s": beta_s, "C_v": cv, "seed": seed, "n": 256, "targets": {}}


def snap(sim, phi):
    write_state(sim, cfg, state_path(tmp, phi), phi)
    out["targets"][str(phi)] = {"step": int(sim.step), "contacts_per_monomer": len(sim.contacts()) / sim.n,
                                "kinetic_over_breaking": stage._kinetic_ratio(sim),
                                "max_kinetic_over_breaking_so_far": stage.max_kinetic_ratio_spanning}


t0 = time.time()
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    run_stages(sim, [stage], {"snapshot": snap, "virial": vs})
out["compress_wall_s"] = time.time() - t0
r = vs.as_arrays()
phi, p = np.asarray(r["filling_factor"]), np.asarray(r["pressure"])
# P(phi) on log bins of phi (each bin the mean of its 2000-step windows)
edges = np.geomspace(0.05, 0.4, 13)
idx = np.digitize(phi, edges)
out["pressure_vs_phi"] = [{"phi": float(np.exp(np.log(phi[idx == k]).mean())), "pressure_Pa": float(p[idx == k].mean())}
                          for k in range(1, len(edges)) if np.any(idx == k)]
out["stretch"] = {}
for phi_init in (0.2, 0.3, 0.4):
    t1 = time.time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = run_tensile(TensileConfig(n=256, material="silicate", radius=0.6e-6, seed=seed,
                                        initial_state=state_path(tmp, phi_init)),
                          out=os.path.join(tmp, f"t{phi_init}.h5md"), plots=False, log_stream=open(os.devnull, "w"))
    out["stretch"][str(phi_init)] = {"ratio_to_eq33": res["ratio_to_eq33"], "tensile_strength_Pa": res["tensile_strength_Pa"],
                                     "steps": res["steps"], "wall_s": time.time() - t1}
print(json.dumps(out))
with open(out_path, "w") as f:
    json.dump(out, f, indent=1)
