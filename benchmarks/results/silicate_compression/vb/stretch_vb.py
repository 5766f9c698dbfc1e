"""Silicate phi_init = 0.4 (static compression, C_v = 2.5e-6), seed 1: the stretch at v_b = 0.05 c_s,eff
against the sweep's 0.2 c_s,eff, from the same state."""
import json, sys, time, warnings
from granular_fw.protocol.pipeline import run_tensile
from granular_fw.protocol.tensile import TensileConfig
state, ratio, out = sys.argv[1], float(sys.argv[2]), sys.argv[3]
t0 = time.time()
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    res = run_tensile(TensileConfig(n=1024, material="silicate", radius=0.6e-6, compression_rate=2.5e-6,
                                    boundary_speed_ratio=ratio, initial_state=state, threads=1),
                      out=out.replace(".json", ".h5md"), plots=False, log_stream=open(out.replace(".json", ".log"), "w"))
keep = {k: v for k, v in res.items() if not isinstance(v, (dict, list)) or k == "stress_curve"}
keep["wall_s"] = time.time() - t0
json.dump(keep, open(out, "w"), indent=1, default=str)
print(ratio, res["ratio_to_eq33"], res["tensile_strength_coarse_Pa"] / res["eq33_prediction_Pa"], res["phi_at_peak_coarse_over_phi_init"])
