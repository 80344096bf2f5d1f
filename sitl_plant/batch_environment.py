"""Wind and sensor noise of N vehicles, each from its own seeded streams (`BatchEnvironment`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sitl_plant.batch_contact import Arr
from sitl_plant.environment import NoiseConfig, WindConfig


class BatchEnvironment:
    """Wind and sensor noise of N vehicles: each vehicle's own seeded streams, drawn in the
    same order as `environment.WindField` and `Simulator.measure` draw them (numpy's generators
    produce the same numbers whether drawn one by one or in blocks)."""

    BLOCK = 1024

    def __init__(
        self,
        winds: list[WindConfig | None],
        noises: list[NoiseConfig | None],
        seeds: list[int],
        dt_s: float,
    ) -> None:
        n = len(winds)
        self.n = n
        seqs = [np.random.SeedSequence(s).spawn(2) for s in seeds]
        self.wind_on = np.array([w is not None for w in winds])
        self.mean = np.zeros((n, 3))
        self.std = np.zeros((n, 3))
        self.a = np.zeros(n)
        self.b = np.zeros(n)
        self.gust = np.zeros((n, 3))
        self.wind_rng: dict[int, np.random.Generator] = {}
        for i, w in enumerate(winds):
            if w is None:
                continue
            rng = np.random.default_rng(seqs[i][0])
            self.mean[i] = w.mean_ned_m_s
            self.std[i] = w.turbulence_std_m_s
            self.a[i] = math.exp(-dt_s / w.correlation_time_s)
            self.b[i] = math.sqrt(1.0 - self.a[i] * self.a[i])
            self.gust[i] = [float(s) * float(rng.standard_normal()) for s in self.std[i]]
            if np.any(self.std[i] > 0.0):
                self.wind_rng[i] = rng
        self.turb = np.array(sorted(self.wind_rng), dtype=int)
        self.any_wind = bool(np.any(self.wind_on))
        self.all_turb = self.turb.size == n
        self._wblock = np.zeros((self.BLOCK, len(self.turb), 3))
        self._wi = self.BLOCK
        self.noise_on = np.array([z is not None for z in noises])
        self.noise_idx = np.nonzero(self.noise_on)[0]
        self.noise_rng = [np.random.default_rng(seqs[i][1]) for i in self.noise_idx]
        cols = ("pos_std_m", "vel_std_m_s", "gyro_std_rad_s", "att_std_rad")
        self.nstd = {c: np.array([getattr(noises[i], c) for i in self.noise_idx]) for c in cols}
        self.att_draws = np.array([noises[i].att_std_rad > 0.0 for i in self.noise_idx])  # type: ignore[union-attr]
        self._nblock: Arr = np.zeros((0, 0, 15))
        self._ni = self.BLOCK

    def wind_step(self) -> Any:
        """The wind of every vehicle for this step (3, N) (0.0 without wind anywhere), then
        the turbulence advanced."""
        if not self.any_wind:
            return 0.0
        m, g = self.mean, self.gust
        cur = (m + g).T
        if self.turb.size:
            if self._wi >= self.BLOCK:
                blk = [self.wind_rng[int(i)].standard_normal((self.BLOCK, 3)) for i in self.turb]
                self._wblock = np.stack(blk, axis=1)
                self._wi = 0
            nz = self._wblock[self._wi]
            self._wi += 1
            if self.all_turb:
                self.gust = self.a[:, None] * g + self.b[:, None] * self.std * nz
            else:
                t = self.turb
                a, b, s = self.a[t, None], self.b[t, None], self.std[t]
                g[t] = a * g[t] + b * s * nz
        return cur

    def _noise_draws(self) -> Arr:
        """This measurement's draws (vehicles with noise, 15 columns; 12 without attitude
        noise, the rest zero), from blocks of each vehicle's stream."""
        if self._ni >= self.BLOCK:
            blk = np.zeros((len(self.noise_rng), self.BLOCK, 15))
            for j, (rng, att) in enumerate(zip(self.noise_rng, self.att_draws, strict=True)):
                k = 15 if att else 12
                blk[j, :, :k] = rng.standard_normal((self.BLOCK, k))
            self._nblock = blk
            self._ni = 0
        out: Arr = self._nblock[:, self._ni, :]
        self._ni += 1
        return out

    def measure(self, s: list[Arr]) -> list[Arr]:
        """pos, vel, q, omega (13 arrays) with each vehicle's noise (`Simulator.measure`)."""
        if self.noise_idx.size == 0:
            return [x.copy() for x in s]
        out = [x.copy() for x in s]
        idx = self.noise_idx
        d = self._noise_draws()
        st = self.nstd
        for k in range(3):
            out[k][idx] = s[k][idx] + st["pos_std_m"] * d[:, k]
            out[3 + k][idx] = s[3 + k][idx] + st["vel_std_m_s"] * d[:, 3 + k]
            out[10 + k][idx] = s[10 + k][idx] + st["gyro_std_rad_s"] * d[:, 6 + k]
        att = idx[self.att_draws]
        if att.size:
            j = np.nonzero(self.att_draws)[0]
            rot = st["att_std_rad"][j, None] * d[j, 12:15]
            nrm = np.sqrt(rot[:, 0] * rot[:, 0] + rot[:, 1] * rot[:, 1] + rot[:, 2] * rot[:, 2])
            half = 0.5 * nrm
            small = nrm < 1e-12
            bw = np.where(small, 1.0, np.cos(half))
            sv = np.sin(half)[:, None] * rot / np.where(small, 1.0, nrm)[:, None]
            bx, by, bz = (np.where(small, 0.0, sv[:, i]) for i in range(3))
            aw, ax, ay, az = (s[6 + i][att] for i in range(4))
            qw = aw * bw - ax * bx - ay * by - az * bz
            qx = aw * bx + ax * bw + ay * bz - az * by
            qy = aw * by - ax * bz + ay * bw + az * bx
            qz = aw * bz + ax * by - ay * bx + az * bw
            nq = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            sgn = np.where(qw / nq < 0.0, -1.0, 1.0)
            for i, comp in enumerate((qw, qx, qy, qz)):
                out[6 + i][att] = comp / nq * sgn
        return out
