"""Contact-microphone vibration at 44.1 kHz from the terrain under the vibration wheel.

A physical-looking, cheap model (self-supervised paper Sec. II.B; vibration sensing as in its
refs. [14, 15]): the microphone on the right-front suspension hears

- grouser impacts, one per grouser passing under the wheel (period from the wheel rate), and
  random micro-impacts from the ground's texture (rate proportional to the wheel's rim speed
  r omega, which rolls and slides over it): on rock, sharp
  (a ~0.1 ms contact) so they ring the rover's structural resonances up to 12 kHz; on sand, soft
  (~2.5 ms contact: only the low modes); on grass, softer still and damped;
- continuous contact noise: sand's grain hiss, grass's rustle, rock's scraping, each a band of
  coloured noise partly shaped by the structure;
- motor and gear noise common to all terrains (a whine at a multiple of the wheel rate with
  harmonics, a PWM tone, broadband brush noise);
- sensor noise, and a gain that differs between logs and drifts slowly within one.

The terrain enters through the fractions of the wheel's contact patch on each class, so the
signal is a mixture at transitions. Each log draws its own structural resonance shifts,
gains and terrain "character" (how rough this rock is, how thick this grass), so classes
overlap: a good 1-s Welch-PSD SVM is well below 100 % accurate.

Synthesis is vectorised per block (``block_s`` seconds): impulse trains convolved with impulse
responses by FFT overlap-add (tails carried across blocks), noise coloured in the frequency
domain. Memory is bounded by the block length.
"""

from __future__ import annotations

import numpy as np
from scipy import fft as sp_fft
from scipy import signal

from replay.sim.world import TERRAIN_NAMES

__all__ = ["VibrationSynth"]

_MODES_HZ = np.array([230, 520, 880, 1350, 2100, 2900, 3900, 5200, 6600, 8300, 10100, 11700], dtype=float)
_IR_LEN = 4096
_V0 = 0.03

# per class: contact pulse width (s), grouser impact amplitude, micro-impact rate (1/s at 3 cm/s)
# and amplitude, continuous-noise level and band (Hz)
_CLASS = {
    "sand": dict(pulse_s=2.5e-3, grouser=0.40, rate=15.0, micro=0.06, noise=0.025, band=(1000.0, 4000.0)),
    "rock": dict(pulse_s=0.10e-3, grouser=1.50, rate=80.0, micro=0.50, noise=0.008, band=(300.0, 11000.0)),
    "grass": dict(pulse_s=5.0e-3, grouser=0.20, rate=25.0, micro=0.05, noise=0.012, band=(2500.0, 9000.0)),
}


def _band(f, lo, hi):
    """Smooth band-pass magnitude (2nd-order-like skirts)."""
    f = np.maximum(f, 1.0)
    return 1.0 / np.sqrt((1 + (lo / f) ** 4) * (1 + (f / hi) ** 4))


class VibrationSynth:
    """Stateful block synthesiser for one traverse; call ``block`` for consecutive spans."""

    def __init__(self, fs_hz: float, traj, rng: np.random.Generator, wheel_radius_m: float = 0.10):
        self.fs = float(fs_hz)
        self.wheel_radius_m = float(wheel_radius_m)
        self.traj = traj
        self.rng = rng
        fs = self.fs
        nyq = 0.5 * fs
        # per-log structure: resonances shifted (common + individual), damping and weights
        shift = (1 + rng.normal(0, 0.008)) * (1 + rng.normal(0, 0.004, _MODES_HZ.size))
        freqs = _MODES_HZ * shift
        keep = freqs < 0.95 * nyq
        freqs = freqs[keep]
        zeta = rng.uniform(0.012, 0.022, freqs.size)
        amp = rng.uniform(0.75, 1.0, freqs.size) * (freqs / 1000.0) ** 0.9  # light, stiff structure: high modes ring
        t = np.arange(_IR_LEN) / fs
        ir = np.zeros(_IR_LEN)
        for f, z, a in zip(freqs, zeta, amp):
            ir += a * np.exp(-z * 2 * np.pi * f * t) * np.sin(2 * np.pi * f * np.sqrt(1 - z * z) * t)
        ir[0] += 0.3  # a little direct path
        ir /= np.sqrt(np.sum(ir**2))
        self.mode_hz = freqs
        self._f_table = np.fft.rfftfreq(_IR_LEN, 1 / fs)
        struct_mag = np.abs(np.fft.rfft(ir))
        struct_mag /= struct_mag.mean()
        self._ir_imp, self._noise_mag = {}, {}
        self.gain_class = {}
        for k, name in enumerate(TERRAIN_NAMES):
            p = _CLASS[name]
            w = max(int(round(p["pulse_s"] * fs)), 1)
            pulse = np.sin(np.pi * (np.arange(w) + 0.5) / w) if w > 1 else np.ones(1)
            pulse /= pulse.sum()
            self._ir_imp[k] = np.convolve(pulse, ir)[:_IR_LEN]
            self._noise_mag[k] = _band(self._f_table, *p["band"]) * (0.4 + 0.6 * struct_mag)
            self.gain_class[k] = float(np.exp(rng.normal(0, 0.05)))
        # motor brush noise (0.006 rms over its band) plus white sensor noise (0.002 rms)
        motor = _band(self._f_table, 150.0, 2500.0) * (0.6 + 0.4 * struct_mag)
        motor *= 0.004 / np.sqrt(np.mean(motor**2))
        self._motor_mag = np.sqrt(motor**2 + 0.002**2)
        self.gain = float(np.exp(rng.normal(0, 0.05)))
        self.whine_hz_per_rad_s = rng.uniform(1150, 1350)  # ~370 Hz at 0.3 rad/s
        self.pwm_hz = rng.uniform(7600, 8000)
        self.n_grousers = 12
        # slow gain drift and terrain "character" along the wheel track (rough rock, thick grass)
        dur = traj.duration_s + 1.0
        self._drift_t = np.arange(0.0, dur + 20.0, 5.0)
        self._drift = np.exp(0.06 * _smooth_walk(rng, self._drift_t.size, 4))
        self._char_x = np.arange(traj.vib_wheel_x_m.min() - 1, traj.vib_wheel_x_m.max() + 1, 0.1)
        self._char = {k: np.exp(0.35 * _smooth_walk(rng, self._char_x.size, 8)) for k in range(len(TERRAIN_NAMES))}
        # look-alike stretches along the track: pebbles in sand sound like rock, sand-dusted rock
        # and thin grass over sand sound like sand (the label stays the true terrain)
        self._mimic = {0: 1, 1: 0, 2: 0}
        self._mimic_amount = {k: 0.8 / (1 + np.exp(-5.0 * (_smooth_walk(rng, self._char_x.size, 6) - 1.3)))
                              for k in range(len(TERRAIN_NAMES))}
        self._tail = np.zeros(_IR_LEN - 1)
        self._mag_cache = {}
        self._phase = 0.0
        self._n_done = 0

    def _envelope(self, ts_coarse, arr, n, step):
        """Per-sample envelope: ``arr`` (trajectory rate) at coarse times, held for ``step`` samples."""
        return np.repeat(np.interp(ts_coarse, self.traj.t_s, arr).astype(np.float32), step)[:n]

    def _noise(self, mag_table, f_blk, n):
        """Coloured Gaussian noise of ``n`` samples drawn directly in the frequency domain."""
        key = (id(mag_table), n)
        mag = self._mag_cache.get(key)
        if mag is None:
            mag = np.interp(f_blk, self._f_table, mag_table).astype(np.float32) * np.float32(np.sqrt(n / 2.0))
            self._mag_cache[key] = mag
        nb = mag.size
        spec = (self.rng.standard_normal(nb, dtype=np.float32) + 1j * self.rng.standard_normal(nb, dtype=np.float32))
        spec *= mag
        return sp_fft.irfft(spec, n)

    def block(self, n: int) -> np.ndarray:
        """The next ``n`` samples (float64, physical units, |x| < 1)."""
        fs, rng, tr = self.fs, self.rng, self.traj
        step = 44  # envelopes at ~1 kHz
        n0 = self._n_done
        t_start, t_end = n0 / fs, (n0 + n) / fs
        tc = (n0 + np.arange(0, n, step) + step / 2) / fs
        # rim speed r omega: a slipping wheel still scrapes the ground at its rim speed
        speed = self._envelope(tc, tr.omega_rad_s * self.wheel_radius_m, n, step)
        omega = self._envelope(tc, tr.omega_rad_s, n, step)
        wx = np.interp(tc, tr.t_s, tr.vib_wheel_x_m)
        frac_true = {k: np.interp(tc, tr.t_s, tr.contact_fractions[:, k]) for k in range(len(TERRAIN_NAMES))}
        frac_c = {k: np.zeros_like(tc) for k in frac_true}
        for k, f in frac_true.items():
            m = np.interp(wx, self._char_x, self._mimic_amount[k])
            frac_c[k] += f * (1 - m)
            frac_c[self._mimic[k]] += f * m
        frac = {k: np.repeat(v.astype(np.float32), step)[:n] for k, v in frac_c.items()}
        present = [k for k in frac if frac[k].max() > 0]
        # grouser impacts: times at which the wheel angle crosses a multiple of 2 pi / N
        pitch = 2 * np.pi / self.n_grousers
        a0 = np.interp(t_start, tr.t_s, tr.wheel_angle_rad)
        a1 = np.interp(t_end, tr.t_s, tr.wheel_angle_rad)
        k0, k1 = int(np.floor(a0 / pitch)) + 1, int(np.floor(a1 / pitch))
        g_t = np.interp(np.arange(k0, k1 + 1) * pitch, tr.wheel_angle_rad, tr.t_s) if k1 >= k0 else np.zeros(0)
        g_idx = np.clip(np.round(g_t * fs).astype(np.int64) - n0, 0, n - 1)
        f_blk = sp_fft.rfftfreq(n, 1 / fs)
        out = np.zeros(n + _IR_LEN - 1)
        cont = np.zeros(n, dtype=np.float32)
        for k in present:
            p = _CLASS[TERRAIN_NAMES[k]]
            ch = np.repeat(np.interp(wx, self._char_x, self._char[k]).astype(np.float32), step)[:n]
            weight = frac[k] * np.float32(self.gain_class[k])
            exc = np.zeros(n)
            if g_idx.size:
                exc[g_idx] += p["grouser"] * weight[g_idx] * np.exp(rng.normal(0, 0.25, g_idx.size))
            n_cand = rng.poisson(p["rate"] * 3.0 * n / fs)
            if n_cand:
                idx = np.sort(rng.integers(0, n, n_cand))
                accept = rng.random(n_cand) * 3.0 < np.minimum(speed[idx] / _V0 * ch[idx], 3.0)
                idx = idx[accept]
                amps = p["micro"] * weight[idx] * rng.lognormal(0.0, 0.7, idx.size) * np.sqrt(ch[idx])
                np.add.at(exc, idx, amps)
            out += signal.oaconvolve(exc, self._ir_imp[k])
            env = np.float32(p["noise"]) * np.sqrt(speed * np.float32(1 / _V0) * ch) * weight
            cont += self._noise(self._noise_mag[k], f_blk, n) * env
        out[: self._tail.size] += self._tail
        self._tail = out[n:].copy()
        y = out[:n].astype(np.float32) + cont
        # motor and gear noise, common to all terrains; sensor noise (white) in the same draw
        f_whine = np.float64(self.whine_hz_per_rad_s) * omega
        phase = self._phase + (2 * np.pi / fs) * np.cumsum(f_whine, dtype=np.float64)
        self._phase = float(phase[-1] % (2 * np.pi))
        ph = phase.astype(np.float32)
        y += np.float32(0.012) * np.sin(ph) + np.float32(0.006) * np.sin(2 * ph + np.float32(0.7))
        y += np.float32(0.003) * np.sin(3 * ph + np.float32(1.9))
        tt = ((n0 + np.arange(n)) % int(fs)) / fs  # exact phase every second (pwm_hz is not integral)
        y += np.float32(0.002) * np.sin((2 * np.pi * self.pwm_hz * (tt + (n0 // int(fs)))) % (2 * np.pi)).astype(np.float32)
        y += self._noise(self._motor_mag, f_blk, n)
        drift = np.interp(np.arange(t_start, t_end, step / fs), self._drift_t, self._drift).astype(np.float32)
        y *= np.float32(self.gain) * np.repeat(drift, step)[:n]
        self._n_done += n
        return (0.98 * np.tanh(y / np.float32(0.98))).astype(np.float64)


def _smooth_walk(rng, n, width):
    """Unit-std smooth random sequence (white noise convolved with a Hann window)."""
    raw = rng.standard_normal(n + 2 * width)
    k = np.hanning(2 * width + 1)
    s = np.convolve(raw, k, mode="same")[width:-width]
    return s / (s.std() + 1e-12)
