"""Calls a model's pair kernel on one pair, outside the engine (kinematic tests)."""

import numpy as np


class PairHarness:
    def __init__(self, model, effects=None, ledger=True):
        self.model = model
        self.effects = model.check_effects(effects)
        self.kernel = model.build_pair_kernel(self.effects, ledger)
        self.p = model.params()
        nh = len(model.history_fields)
        self.hist = np.zeros((1, nh))
        self.fc = np.zeros((1, 3))
        self.ti = np.zeros((1, 3))
        self.tj = np.zeros((1, 3))
        self.diss = np.zeros((1, max(len(model.dissipation_channels), 1)))
        self.touching = 0
        self.dt = model.default_dt()

    def __call__(self, sep, th_i=(0, 0, 0), th_j=(0, 0, 0), dv=(0, 0, 0), force_create=False):
        t = 2 if force_create else self.touching
        self.touching = self.kernel(self.p, 0, t, self.hist, float(sep[0]), float(sep[1]), float(sep[2]),
                                    float(dv[0]), float(dv[1]), float(dv[2]), float(th_i[0]), float(th_i[1]),
                                    float(th_i[2]), float(th_j[0]), float(th_j[1]), float(th_j[2]), self.dt,
                                    self.fc, self.ti, self.tj, self.diss, 0)
        return self.fc[0].copy(), self.ti[0].copy(), self.tj[0].copy()

    @property
    def ni(self):
        return self.hist[0, 0:3].copy()

    @property
    def nj(self):
        return self.hist[0, 3:6].copy()

    def dissipated(self, channel):
        return self.diss[0, self.model.dissipation_channels.index(channel)]
