"""A re-implementation of v2e's ``EventEmulator.generate_events`` (CPU, torch), the DVS benchmark's peer.

v2e (Hu, Liu, Delbruck, CVPRW 2021; github.com/SensorsINI/v2e, ``v2ecore/emulator.py``
and ``emulator_utils.py``) cannot be installed here, so this module re-implements
its event loop, written from v2e's source, step for step: the float64-rounded
lin-log (ray ``x ln(20)/20`` below 20 DN), the intensity-dependent IIR low-pass
(``eps = (I + 20)/275 * dt / tau``), the leak subtracted from the memorised
level with a per-frame jitter, per-pixel Gaussian thresholds clamped at 0.01,
the counts ``floor(diff / C)``, and then one full-frame pass per "iteration"
i = 1 .. max count, stamping every event of iteration i at
``t_prev + i * dt / n_iters``, drawing shot noise per iteration and per pixel
(rate scaled by nominal / actual threshold), applying the refractory period,
and shuffling each iteration's events (``torch.randperm``), as v2e does.
Its output is v2e's: a float32 (N, 4) array of [t seconds, x, y, p].  It is not
v2e itself: figures measured against it are against this re-implementation,
in float32 torch on the CPU as v2e runs there.  GraspLab never imports it.
"""

from __future__ import annotations

import math

import numpy as np


class V2EReimplEmulator:
    """v2e's ``EventEmulator`` event loop (see the module docstring); parameters in v2e's names and units.

    ``generate_events(frame, t_s)`` takes one (H, W) luminance frame (DN) and
    its time in float seconds and returns v2e's (N, 4) float32 events, or
    None; ``emulate(frames, t_us)`` runs it over a stack and stacks the output.
    """

    def __init__(self, pos_thres=0.2, neg_thres=0.2, sigma_thres=0.03, cutoff_hz=0.0, leak_rate_hz=0.0,
                 shot_noise_rate_hz=0.0, refractory_period_s=0.0, leak_jitter_fraction=0.1,
                 noise_rate_cov_decades=0.1, seed=0):
        import torch

        self.torch = torch
        self.gen = torch.Generator().manual_seed(seed)
        self.pos_nominal, self.neg_nominal, self.sigma = pos_thres, neg_thres, sigma_thres
        self.cutoff_hz, self.leak_rate_hz, self.shot_hz = cutoff_hz, leak_rate_hz, shot_noise_rate_hz
        self.refractory_s, self.leak_jitter, self.cov_decades = refractory_period_s, leak_jitter_fraction, \
            noise_rate_cov_decades
        self.base = None

    @classmethod
    def from_params(cls, params: dict, seed: int = 0) -> "V2EReimplEmulator":
        """The peer with a ``DVSEmulator``'s parameters (``emu.params``), in v2e's names."""
        return cls(pos_thres=params["pos_thres"], neg_thres=params["neg_thres"], sigma_thres=params["sigma_thres"],
                   cutoff_hz=params["cutoff_hz"], leak_rate_hz=params["leak_rate_hz"],
                   shot_noise_rate_hz=params["shot_noise_rate_hz"], refractory_period_s=params["refractory_us"] * 1e-6,
                   leak_jitter_fraction=params["leak_jitter_frac"], seed=seed)

    def _lin_log(self, x, threshold=20.0):
        torch = self.torch
        x = x.double()
        f = (1.0 / threshold) * math.log(threshold)
        y = torch.where(x <= threshold, x * f, torch.log(x))
        return (torch.round(y * 1e8) / 1e8).float()

    def _init(self, frame):
        torch = self.torch
        self.base = self._lin_log(frame)
        self.lp0, self.lp1 = self.base.clone(), self.base.clone()
        self.pos_thres, self.neg_thres = self.pos_nominal, self.neg_nominal
        if self.sigma > 0:
            self.pos_thres = torch.clamp(torch.normal(self.pos_nominal, self.sigma, size=frame.shape,
                                                      generator=self.gen), min=0.01)
            self.neg_thres = torch.clamp(torch.normal(self.neg_nominal, self.sigma, size=frame.shape,
                                                      generator=self.gen), min=0.01)
        self.pos_pre_prob = self.pos_nominal / self.pos_thres
        self.neg_pre_prob = self.neg_nominal / self.neg_thres
        if self.leak_rate_hz > 0:
            self.noise_rate_array = torch.exp(math.log(10) * self.cov_decades
                                              * torch.randn(frame.shape, generator=self.gen))
        if self.refractory_s > 0:
            self.timestamp_mem = torch.zeros(frame.shape) - self.refractory_s

    def generate_events(self, new_frame, t_frame: float):
        torch = self.torch
        new_frame = torch.tensor(new_frame, dtype=torch.float32)
        if self.base is None:
            self._init(new_frame)
            self.t_previous = t_frame
            return None
        log_new = self._lin_log(new_frame)
        delta_time = t_frame - self.t_previous
        inten01 = (new_frame + 20) / 275.0 if (self.cutoff_hz > 0 or self.shot_hz > 0) else None
        if self.cutoff_hz > 0:  # v2e's low_pass_filter: 1st order IIR, output = previous first stage
            tau = 1 / (math.pi * 2 * self.cutoff_hz)
            eps = torch.clamp(inten01 * (delta_time / tau), max=1)
            self.lp0, self.lp1 = (1 - eps) * self.lp0 + eps * log_new, self.lp0
        else:
            self.lp0, self.lp1 = log_new, log_new
        if self.leak_rate_hz > 0:  # v2e's subtract_leak_current
            rand = torch.randn(self.noise_rate_array.shape, generator=self.gen)
            rate = self.leak_rate_hz * self.noise_rate_array * (1 - self.leak_jitter * rand)
            self.base = self.base - delta_time * rate * self.pos_thres
        diff = self.lp1 - self.base
        pos_evts = torch.div(torch.relu(diff), self.pos_thres, rounding_mode="floor").type(torch.int32)
        neg_evts = torch.div(torch.relu(-diff), self.neg_thres, rounding_mode="floor").type(torch.int32)
        num_iters = int(max(pos_evts.max(), neg_evts.max()))
        if self.shot_hz > 0:
            num_iters = max(num_iters, 1)  # v2e divides by num_iters; one pass carries the noise of a quiet frame
        final_pos = torch.zeros(pos_evts.shape, dtype=torch.int32)
        final_neg = torch.zeros(pos_evts.shape, dtype=torch.int32)
        events = []
        if num_iters > 0:
            ts = torch.linspace(self.t_previous + delta_time / num_iters, t_frame, num_iters, dtype=torch.float32)
        if self.shot_hz > 0:
            factor = ((self.shot_hz / 2) * delta_time / num_iters) * ((0.25 - 1) * inten01 + 1)
            one_minus_on_prob = 1 - factor * self.pos_pre_prob
            off_prob = factor * self.neg_pre_prob
            rand01 = torch.rand([num_iters] + list(inten01.shape), generator=self.gen)
        for i in range(num_iters):
            pos_cord = pos_evts >= i + 1
            neg_cord = neg_evts >= i + 1
            if self.shot_hz > 0:
                pos_cord = torch.logical_or(pos_cord, rand01[i] > one_minus_on_prob)
                neg_cord = torch.logical_or(neg_cord, rand01[i] < off_prob)
            if self.refractory_s > 0:
                pos_cord = (pos_cord * ts[i] - self.timestamp_mem) > self.refractory_s
                neg_cord = (neg_cord * ts[i] - self.timestamp_mem) > self.refractory_s
                self.timestamp_mem = torch.where(pos_cord, ts[i], self.timestamp_mem)
                self.timestamp_mem = torch.where(neg_cord, ts[i], self.timestamp_mem)
            final_pos += pos_cord
            final_neg += neg_cord
            pos_xy = pos_cord.nonzero(as_tuple=True)
            neg_xy = neg_cord.nonzero(as_tuple=True)
            n_pos, n_neg = pos_xy[0].shape[0], neg_xy[0].shape[0]
            if n_pos + n_neg > 0:
                ev = torch.ones((n_pos + n_neg, 4), dtype=torch.float32)
                ev[:, 0] *= ts[i]
                ev[:n_pos, 1], ev[:n_pos, 2] = pos_xy[1], pos_xy[0]
                ev[n_pos:, 1], ev[n_pos:, 2] = neg_xy[1], neg_xy[0]
                ev[n_pos:, 3] *= -1
                events.append(ev[torch.randperm(ev.shape[0], generator=self.gen)])
        self.base += final_pos * self.pos_thres
        self.base -= final_neg * self.neg_thres
        self.t_previous = t_frame
        return torch.vstack(events).numpy() if events else None

    def emulate(self, frames, t_us) -> np.ndarray:
        """Every frame through ``generate_events`` (times converted to seconds); (N, 4) float32."""
        out = [self.generate_events(f, float(t) * 1e-6) for f, t in zip(frames, t_us)]
        out = [o for o in out if o is not None]
        return np.vstack(out) if out else np.zeros((0, 4), np.float32)
