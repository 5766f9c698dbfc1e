"""Silicate phi_init = 0.4, seed 1, from the sweep's state, with the stop rule off (runs to 0.35 phi_init)."""
import functools, json, sys
import granular_fw.protocol.pipeline as pl
from granular_fw.protocol.config import TensileConfig
from granular_fw.protocol.stages import Stretch
phi = float(sys.argv[1]); state = sys.argv[2]; out = sys.argv[3]
pl.Stretch = functools.partial(Stretch, stop_windows=10**6)
cfg = TensileConfig(material="silicate", radius=0.6e-6, phi_init=phi, seed=1, initial_state=state)
res = pl.run_tensile(cfg, out=out + ".h5md", plots=False)
json.dump({k: v for k, v in res.items() if k != "plots"}, open(out + ".json", "w"))
c = res["stress_curve"]
print(res["tensile_strength_coarse_Pa"], res["eq33_prediction_Pa"], res["stop_reason"])
for f, p in zip(c["filling_factor_coarse"], c["tensile_stress_coarse_Pa"]):
    print("%.3f %.4g" % (f / phi, p))
