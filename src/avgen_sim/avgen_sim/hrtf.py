"""Two ears on a head: how one arrival (a delayed, scaled impulse from a direction) reaches the
left and right ear.

:class:`SphericalHead` is Brown & Duda's (1998) structural model: per ear a delay (Woodworth's
ray-tracing formula, so the interaural time difference is ``a/c (psi + sin psi)``) and a
one-pole/one-zero head-shadow filter ``H(s, alpha) = (1 + alpha s / 2w0) / (1 + s / 2w0)``,
``w0 = c / a``, whose high-frequency gain ``alpha`` goes from 2 (+6 dB, ear facing the source)
to 0.1 (-20 dB, shadowed). ``H`` is linear in alpha, ``H = P + alpha (1 - P)`` with the fixed
low-pass ``P``, so all arrivals of a response are rendered with two impulse trains per ear and
one fixed filter: exact for any number of arrivals, at the cost of one IIR pass.

:class:`SofaHRTF` uses a measured head instead: HRIRs from a SOFA file (AES69,
``SimpleFreeFieldHRIR`` convention), nearest measured direction per arrival.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from avgen_sim import kernels as _kernels
from avgen_sim.errors import SoundError
from avgen_sim.lazy import scipy_signal

SPEED_OF_SOUND = 343.0
FRAC_TAPS = 16  # windowed-sinc fractional delay kernel length
MAX_SOFA_VALUES = 50_000_000  # HRIR values read from a SOFA file (400 MB as float64); real sets hold a few M


@functools.lru_cache(maxsize=16)
def _head_lowpass(w0: float, sample_rate: int) -> tuple[np.ndarray, np.ndarray]:
    return scipy_signal().bilinear([1.0], [1.0 / (2 * w0), 1.0], fs=sample_rate)


def fractional_kernels(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Windowed-sinc (Lanczos) kernels placing unit impulses at fractional sample times ``t``.

    Returns (start index (M,), kernels (M, FRAC_TAPS)); kernel k of arrival i lands on sample
    ``start[i] + k``. The kernel is centred on t, so the energy peak is at t."""
    half = FRAC_TAPS // 2
    base = np.floor(t).astype(np.int64)
    frac = t - base
    n = np.arange(-half + 1, half + 1)  # taps relative to floor(t)
    x = n[None, :] - frac[:, None]
    kernels = np.sinc(x) * np.sinc(x / half)
    return base - half + 1, kernels


def scatter(out: np.ndarray, start: np.ndarray, kernels: np.ndarray, weights: np.ndarray) -> None:
    """Add ``weights[i] * kernels[i]`` at ``start[i]`` into ``out`` (clipped to its length)."""
    idx = start[:, None] + np.arange(kernels.shape[1])[None, :]
    vals = kernels * weights[:, None]
    ok = (idx >= 0) & (idx < len(out))
    np.add.at(out, idx[ok], vals[ok])


def ear_angles(directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Angles [rad] between arrival directions (M, 3) in the head frame (x forward, y left, z up)
    and the left (+y) and right (-y) ear axes."""
    d = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    left = np.arccos(np.clip(d[:, 1], -1.0, 1.0))
    right = np.arccos(np.clip(-d[:, 1], -1.0, 1.0))
    return left, right


@dataclass(frozen=True)
class SphericalHead:
    radius: float = 0.0875  # m, average adult head
    alpha_min: float = 0.1
    theta_min_deg: float = 150.0
    speed_of_sound: float = SPEED_OF_SOUND

    def ear_delay(self, theta: np.ndarray) -> np.ndarray:
        """Woodworth delay [s] of an ear for arrivals at angle theta from its axis (vs the head
        centre): negative when the ear faces the source."""
        a_c = self.radius / self.speed_of_sound
        return np.where(theta < np.pi / 2, -a_c * np.cos(theta), a_c * (theta - np.pi / 2))

    def shadow_alpha(self, theta: np.ndarray) -> np.ndarray:
        return (1 + self.alpha_min / 2) + (1 - self.alpha_min / 2) * np.cos(
            theta / np.deg2rad(self.theta_min_deg) * np.pi
        )

    def lowpass(self, sample_rate: int) -> tuple[np.ndarray, np.ndarray]:
        """Digital P(z) (bilinear transform of 1 / (1 + s / 2w0))."""
        return _head_lowpass(self.speed_of_sound / self.radius, sample_rate)

    def render(
        self,
        times: np.ndarray,
        amplitudes: np.ndarray,
        directions: np.ndarray,
        length: int,
        sample_rate: int,
        lowpass_weights: np.ndarray | None = None,
        diffraction_lp: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """(2, length) impulse response of arrivals (times [s], amplitudes, head-frame directions).

        ``lowpass_weights`` w in [0, 1] blend each arrival with a low-passed copy (diffraction
        loses high frequencies): response = (1 - w) x + w LP(x), again linear, again trains.
        Both ears and all trains are scattered and filtered in one pass each."""
        b, a = self.lowpass(sample_rate)
        w = np.zeros(len(times)) if lowpass_weights is None else lowpass_weights
        theta = np.stack(ear_angles(directions))  # (2 ears, M)
        start, kernels = fractional_kernels(((times[None, :] + self.ear_delay(theta)) * sample_rate).ravel())
        alpha = self.shadow_alpha(theta).ravel()
        amp = np.tile(amplitudes, 2)
        ww = np.tile(w, 2)
        ear = np.repeat([0, 1], len(times))
        diffracted = diffraction_lp is not None and bool(np.any(w > 0))
        weights = [amp * (1 - ww), amp * (1 - ww) * alpha]  # A goes through P, B through 1 - P
        if diffracted:
            weights += [amp * ww, amp * ww * alpha]
        idx = start[:, None] + np.arange(kernels.shape[1])[None, :]
        ok = (idx >= 0) & (idx < length)
        flat = (ear[:, None] * length + idx)[ok]  # (ear, sample) of each kernel tap, flattened
        # bincount sums in input order as np.add.at does (the same values), 3 times faster
        trains = np.stack(
            [np.bincount(flat, (kernels * weight[:, None])[ok], minlength=2 * length) for weight in weights]
        ).reshape(len(weights), 2, length)
        y = scipy_signal().lfilter(b, a, trains[0] - trains[1], axis=-1) + trains[1]
        if diffracted:
            low = scipy_signal().lfilter(b, a, trains[2] - trains[3], axis=-1) + trains[3]
            y += scipy_signal().lfilter(*diffraction_lp, low, axis=-1)
        return y


class SofaHRTF:
    """Measured HRIRs from a SOFA file (SimpleFreeFieldHRIR), resampled to the model's rate."""

    def __init__(self, path: str | Path, sample_rate: int) -> None:
        import h5py

        path = Path(path)
        try:
            f = h5py.File(path, "r")
        except OSError as exc:
            raise SoundError(f"{path}: cannot read SOFA file ({exc})") from None
        with f:
            conv = f.attrs.get("SOFAConventions", b"")
            conv = conv.decode() if isinstance(conv, bytes) else str(conv)
            if conv != "SimpleFreeFieldHRIR":
                raise SoundError(
                    f"{path}: SOFA convention '{conv or 'none'}' is not supported (need SimpleFreeFieldHRIR)"
                )
            try:
                shape = f["Data.IR"].shape  # checked before reading: a file may declare gigabytes
                if shape is None or len(shape) != 3 or shape[1] != 2 or shape[0] < 1 or shape[2] < 1:
                    raise SoundError(f"{path}: Data.IR must be (measurements, 2 receivers, samples), got {shape}")
                if int(np.prod(shape)) > MAX_SOFA_VALUES:
                    raise SoundError(
                        f"{path}: Data.IR is {shape[0]} x {shape[1]} x {shape[2]}, more than the "
                        f"{MAX_SOFA_VALUES // 1_000_000} M values an HRIR set needs"
                    )
                ir = np.asarray(f["Data.IR"], dtype=np.float64)  # (M, R, N)
                rate = float(np.asarray(f["Data.SamplingRate"]).ravel()[0])
                pos = np.asarray(f["SourcePosition"], dtype=np.float64)  # (M, 3)
                pos_type = f["SourcePosition"].attrs.get("Type", b"spherical")
            except KeyError as exc:
                raise SoundError(f"{path}: SOFA file lacks {exc}") from None
            except (OSError, TypeError, ValueError, IndexError, AttributeError) as exc:
                raise SoundError(f"{path}: SOFA file is damaged ({str(exc).splitlines()[0][:160]})") from None
        pos_type = pos_type.decode() if isinstance(pos_type, bytes) else str(pos_type)
        if not np.isfinite(ir).all():
            raise SoundError(f"{path}: Data.IR has NaN or Inf values")
        if not np.abs(ir).max() > 0:
            raise SoundError(f"{path}: Data.IR is silent (all zeros)")
        if not (np.isfinite(rate) and 1000 <= rate <= 384000):
            raise SoundError(f"{path}: sampling rate {rate} Hz is outside 1000..384000 Hz")
        if pos.ndim != 2 or pos.shape != (ir.shape[0], 3) or not np.isfinite(pos).all():
            raise SoundError(
                f"{path}: SourcePosition must be {ir.shape[0]} finite (measurement) x 3 values, got {pos.shape}"
            )
        if pos_type == "cartesian":
            norm = np.linalg.norm(pos, axis=1, keepdims=True)
            if not (norm > 0).all():
                raise SoundError(f"{path}: SourcePosition has a cartesian position at the origin (no direction)")
            dirs = pos / norm
        else:  # azimuth (deg, CCW from front), elevation (deg), distance
            az, el = np.deg2rad(pos[:, 0]), np.deg2rad(pos[:, 1])
            dirs = np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        if int(rate) != sample_rate:
            g = np.gcd(int(rate), sample_rate)
            ir = scipy_signal().resample_poly(ir, sample_rate // g, int(rate) // g, axis=2)
        # Remove the common onset so the file's measurement distance does not add a delay.
        onset = int(np.argmax(np.abs(ir).max(axis=(0, 1)) > 0.05 * np.abs(ir).max()))
        ir = ir[:, :, max(0, onset - FRAC_TAPS) :]
        # Diffuse-field level: the mean HRIR energy over directions and ears is 1, as a unit impulse
        # (the spherical head's, about): the reverberant tail is added after the head model, so an
        # HRIR set measured at its own gain would move the direct-to-reverberant ratio (MIT KEMAR's
        # put the direct sound about 7 dB lower against the tail; localisation_probe).
        self.ir = ir / np.sqrt(np.mean(np.sum(ir**2, axis=2)))
        self.directions = dirs
        self.path = path

    def render(
        self,
        times: np.ndarray,
        amplitudes: np.ndarray,
        directions: np.ndarray,
        length: int,
        sample_rate: int,
        lowpass_weights: np.ndarray | None = None,
        diffraction_lp: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        d = directions / np.linalg.norm(directions, axis=1, keepdims=True)
        nearest = np.argmax(d @ self.directions.T, axis=1)
        start, kernels = fractional_kernels(times * sample_rate)
        out = np.zeros((2, length))
        for i in range(len(times)):
            for ear in range(2):
                k = np.convolve(kernels[i], self.ir[nearest[i], ear]) * amplitudes[i]
                lo = start[i]
                seg_lo, seg_hi = max(lo, 0), min(lo + len(k), length)
                if seg_hi > seg_lo:
                    out[ear, seg_lo:seg_hi] += k[seg_lo - lo : seg_hi - lo]
        if lowpass_weights is not None and diffraction_lp is not None and np.any(lowpass_weights > 0):
            mean_w = float(np.average(lowpass_weights, weights=np.abs(amplitudes)))
            out = (1 - mean_w) * out + mean_w * scipy_signal().lfilter(*diffraction_lp, out, axis=1)
        return out


# -- compiled kernels -------------------------------------------------------------------------------
@_kernels.helper
def _first_order(b, a, x, out, add: bool) -> None:
    """First-order IIR of ``x`` into ``out`` (added when ``add``), transposed direct form II as
    scipy.signal.lfilter runs it (coefficients normalised by a[0])."""
    b0, b1, a1 = b[0] / a[0], b[1] / a[0], a[1] / a[0]
    z = 0.0
    for n in range(x.shape[0]):
        y = z + b0 * x[n]
        z = b1 * x[n] - a1 * y
        if add:
            out[n] += y
        else:
            out[n] = y


@_kernels.jit
def brir_kernel(
    times, amplitudes, dirs, lowpass_w, c, s, a_c, alpha_min, theta_min, fs, b, a, db, da,
    early_n, tail, onset, tail_gain, fade, out,
):  # fmt: skip
    """BRIRModel.brir for the spherical head in one pass: the arrivals turned into the head frame,
    their ear angles, Woodworth delays, shadow gains and fractional-delay taps, the impulse trains,
    the head-shadow and diffraction filters, then the reverberant tail with its fade-in; written
    into ``out`` (2, length) float32. The same formulas as the reference in the same order;
    transcendental functions may round differently in the last bit (libm against NumPy's SIMD)."""
    m = times.shape[0]
    length = out.shape[1]
    half = 8  # FRAC_TAPS // 2 (c, s: NumPy's cos and sin of the listener's yaw)
    diffracted = False
    for i in range(m):
        if lowpass_w[i] > 0:
            diffracted = True
    nw = 4 if diffracted else 2
    trains = np.zeros((nw, 2, early_n))
    for i in range(m):
        hx = c * dirs[i, 0] + s * dirs[i, 1]
        hy = -s * dirs[i, 0] + c * dirs[i, 1]
        hz = dirs[i, 2]
        norm = np.sqrt(hx * hx + hy * hy + hz * hz)
        for e in range(2):
            dy = (hy if e == 0 else -hy) / norm
            theta = np.arccos(min(max(dy, -1.0), 1.0))
            delay = -a_c * np.cos(theta) if theta < np.pi / 2 else a_c * (theta - np.pi / 2)
            t = (times[i] + delay) * fs
            base = np.floor(t)
            frac = t - base
            alpha = (1 + alpha_min / 2) + (1 - alpha_min / 2) * np.cos(theta / theta_min * np.pi)
            w = lowpass_w[i]
            amp = amplitudes[i]
            w0 = amp * (1 - w)
            w1 = amp * (1 - w) * alpha
            w2 = amp * w
            w3 = amp * w * alpha
            start = int(base) - half + 1
            for k in range(2 * half):
                n = start + k
                if n < 0 or n >= early_n:
                    continue
                x = (k - half + 1) - frac
                px = np.pi * (x if x != 0 else 1.0e-20)
                x8 = x / half
                p8 = np.pi * (x8 if x8 != 0 else 1.0e-20)
                tap = (np.sin(px) / px) * (np.sin(p8) / p8)
                trains[0, e, n] += tap * w0
                trains[1, e, n] += tap * w1
                if diffracted:
                    trains[2, e, n] += tap * w2
                    trains[3, e, n] += tap * w3
    y = np.zeros((2, early_n))  # the early part in float64; the tail is added sample by sample below
    x = np.empty(early_n)
    low = np.empty(early_n)
    for e in range(2):
        for n in range(early_n):
            x[n] = trains[0, e, n] - trains[1, e, n]
        _first_order(b, a, x, y[e], False)
        for n in range(early_n):
            y[e, n] += trains[1, e, n]
        if diffracted:
            for n in range(early_n):
                x[n] = trains[2, e, n] - trains[3, e, n]
            _first_order(b, a, x, low, False)
            for n in range(early_n):
                low[n] += trains[3, e, n]
            _first_order(db, da, low, y[e], True)
    count = min(tail.shape[1], length - onset) if onset < length else 0
    for e in range(2):
        for n in range(length):
            v = y[e, n] if n < early_n else 0.0
            k = n - onset
            if 0 <= k < count:
                t = np.float64(tail[e, k]) * tail_gain
                if k < fade:  # np.linspace(0, 1, fade, endpoint=False)[k]
                    t *= k * (1.0 / fade)
                v += t
            out[e, n] = np.float32(v)


def warm_up_kernels() -> None:
    head = SphericalHead()
    lp = scipy_signal().butter(1, 1500.0, fs=16000)
    b, a = head.lowpass(16000)
    one = np.ones(1)
    brir_kernel(
        one * 0.001, one, np.array([[1.0, 0.0, 0.0]]), one * 0.5, 1.0, 0.0, 0.0003, 0.1, 2.6, 16000.0, b, a, *lp,
        64, np.ones((2, 8), dtype=np.float32), 32, 0.1, 4, np.empty((2, 64), dtype=np.float32),
    )  # fmt: skip


_kernels.register_warm_up(__name__, warm_up_kernels)
