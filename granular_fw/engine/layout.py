"""Fixed layouts of the engine's state arrays, shared by the step, the passes and Simulation."""

CHUNK = 512  # pairs or particles per reduction chunk (fixed: results do not depend on threads)

# counters layout (int64)
C_STEP, C_REBUILDS = 0, 1
# work layout (float64)
W_BOUNDARY, W_SX, W_SY, W_SZ, W_DL, W_EKJ = 0, 1, 2, 3, 4, 7
WORK_SIZE = 8
# accum layout (float64): running sums over steps of (virial / V) and (kinetic / V) for windowed
# averages, the step count, and the last instantaneous raw sums; virial entry 3a+b is sum r_a f_b
A_VIR, A_KIN, A_COUNT, A_VIR_LAST, A_KIN_LAST = 0, 9, 18, 19, 28
ACCUM_SIZE = 37
