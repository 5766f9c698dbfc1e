"""Silicate N = 256, seed 2, compressed to phi = 0.4 under the default caps and under slower ones:
the kinetic energy per monomer over E_break, and the contacts per monomer at each target."""
import sys, time, warnings, json
import numpy as np
from granular_fw.protocol.scene import build_simulation
from granular_fw.protocol.stages import Compress, run_stages
from granular_fw.protocol.tensile import TensileConfig
beta, beta_s, cv = (None if a == "none" else float(a) for a in sys.argv[1:4])
cfg = TensileConfig(n=256, phi_init=0.4, seed=2, window=1000, material="silicate", radius=0.6e-6,
                    max_speed_ratio=beta, spanning_speed_ratio=beta_s, compression_rate=cv)
sim = build_simulation(cfg, [])
st = Compress(targets=(0.1, 0.2, 0.3, 0.4), rate=cv, max_speed_ratio=beta, spanning_speed_ratio=beta_s)
out = {}
def snap(sim, phi):
    out[phi] = {"step": int(sim.step), "contacts_per_monomer": len(sim.contacts()) / sim.n,
                "kinetic_over_breaking": st._kinetic_ratio(sim), "max_so_far": st.max_kinetic_ratio_spanning}
t0 = time.time()
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    run_stages(sim, [st], {"snapshot": snap})
print(json.dumps({"beta": beta, "beta_s": beta_s, "C_v": cv, "wall_s": time.time() - t0, "targets": out}))
