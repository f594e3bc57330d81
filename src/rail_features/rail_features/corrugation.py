"""Rail-corrugation features from a wheelset's vertical acceleration (seed 000 §4.1).

Pipeline (Fig. 7 of seed 000):

1. **EEMD** of the vertical axle-box acceleration (:func:`rail_features.eemd.eemd`, ensemble
   size and noise amplitude chosen automatically unless given).
2. **IMF screening** (:func:`screen_imfs`). Corrugation excites the wheelset at
   ``f = V / lambda``; prior knowledge of the corrugation wavelengths worth detecting,
   ``wavelength_range_m`` (default 30 mm to 500 mm), turns into a frequency band at the
   current speed. An IMF is kept when its dominant frequency lies in that band and its
   correlation coefficient with the signal is at least ``1 / correlation_ratio`` of the
   largest such correlation among the in-band IMFs (the "false IMF" rule of Peng et al.
   2005, ratio 10). The kept IMFs are summed into the **high-frequency reconstruction**;
   the kept IMF with the largest energy is reported as the corrugation IMF.
3. **Main frequency** ``f_m`` of the reconstruction: the peak of its Hann-windowed,
   4x zero-padded periodogram inside the band, refined by Gaussian (log-parabolic)
   interpolation (sub-bin accuracy).
4. **Wavelength** seed 000: ``lambda = 1000 V / (3.6 f_m)`` with V in km/h and lambda in mm;
   in SI, ``wavelength_m = speed_mps / f_m``.
5. **Bispectrum** of the reconstruction by the direct method
   (:func:`rail_features.bispectrum.bispectrum`) and **H1..H9** (Table 6) on its magnitude;
   **DCI** (Eq. 14).
6. **Amplitude at the main frequency** (an addition of this project, not of seed 000):
   the sinusoid amplitude of the measured window at ``f_m`` (:func:`amplitude_at`, the
   Hann-windowed DTFT evaluated exactly at ``f_m`` and scaled so that a pure sinusoid of
   amplitude ``A`` gives ``A``). For a linear wheel-rail system the axle-box acceleration at
   the corrugation passing frequency is ``depth x |H(V, f)|``, so this one number carries the
   depth once the vehicle's receptance ``H`` is known (``rail_detect.corrugation_gain``),
   whereas H1..H9 mix it with the window's other content.

Table 6 as implemented, on ``|B(i, j)|`` for bins ``i, j = 1..Q`` (the DC row and column
are dropped, ``i`` is the bin number, natural logarithms, ``log`` of a magnitude is floored
at ``1e-300`` so empty bins stay finite):

* H1 = (1/Q^2) sum_ij |B(i,j)|                         (average value)
* H2 = sum_ij log|B(i,j)|                              (logarithmic sum)
* H3 = sum_i log|B(i,i)|                               (log sum of the diagonal)
* H4 = sum_i i log|B(i,i)|                             (first moment of the diagonal)
* H5 = sum_i (i - H4)^2 log|B(i,i)|                    (second moment of the diagonal)
* H6 = sum_i sum_{j<=i} sqrt(i^2 - j^2) |B(i,i)|       ("central moment"; the paper's
  double sum of sqrt(i^2 - j^2) |B(i,i)| is imaginary for j > i; only its real terms,
  j <= i, are summed. The formula is otherwise kept as printed, with B(i,i).)
* H7, H8, H9 = -sum_ij P_n log P_n with P_n = |B|^n / sum |B|^n, n = 1, 2, 3 (entropies)

H2..H5 are sums of logarithms, so they depend on the unit of the signal (m/s^2 here) and on
the normalisation of the Fourier transform; the paper defines them this way and names ``X``
"the Fourier transform of the signal", so the features use the plain DFT sum of each
windowed segment (``bispectrum_scaling="dft"``, see :mod:`rail_features.bispectrum`). With
that scaling |B| of an axle-box signal is mostly > 1, the log sums are positive and grow with
the corrugation amplitude. (With the amplitude normalisation, |B| << 1 for m/s^2 signals,
the log sums are negative and their magnitudes, hence the printed DCI, *fall* with depth.)
H5 multiplies by ``(i - H4)^2`` with the un-normalised H4, so it is by far the largest
feature and the printed ``DCI = sqrt(sum_k H_k^2)`` (Eq. 14) is in practice ``|H5|``; both
are reported as printed. The paper's DCI uses no reference; when a normal-condition
reference (a signal or its H values) is supplied, :class:`CorrugationIndices` also carries
``dci_relative = sqrt(mean_k (H_k / H_ref_k)^2)``, which is 1 on the reference condition and
puts the nine features on one scale (an addition of this project, not of seed 000).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rail_features.bispectrum import Bispectrum, bispectrum
from rail_features.eemd import eemd
from rail_features.validation import check_positive, check_rate, check_signal

__all__ = [
    "FEA1_NAMES",
    "CorrugationIndices",
    "amplitude_at",
    "ImfScreening",
    "bispectral_features",
    "corrugation_indices",
    "depth_characteristic_index",
    "fea1",
    "main_frequency",
    "screen_imfs",
]

FEA1_NAMES: tuple[str, ...] = ("speed_mps", "wavelength_m") + tuple(f"H{k}" for k in range(1, 10)) + (
    "amplitude_mps2",
)
_LOG_FLOOR = 1e-300
_MIN_SAMPLES = 64


def _check_signal(x: np.ndarray, name: str, min_length: int = _MIN_SAMPLES) -> np.ndarray:
    return np.ascontiguousarray(check_signal(x, name, min_length=min_length))


def _band(fs_hz: float, band_hz: tuple[float, float] | None) -> tuple[float, float]:
    nyquist = 0.5 * fs_hz
    if band_hz is None:
        return 0.0, nyquist
    lo, hi = float(band_hz[0]), float(band_hz[1])
    if not (0.0 <= lo < hi):
        raise ValueError(f"band_hz must be (low, high) with 0 <= low < high Hz, got {band_hz}")
    if lo >= nyquist:
        raise ValueError(f"band_hz low edge {lo} Hz is at or above Nyquist {nyquist} Hz")
    return lo, min(hi, nyquist)


def main_frequency(x: np.ndarray, fs_hz: float, band_hz: tuple[float, float] | None = None) -> float:
    """Frequency of the largest spectral peak of ``x`` (Hz), with sub-bin interpolation.

    Hann-windowed periodogram zero-padded to at least 4x the record length; the largest bin
    inside ``band_hz`` (default 0 to Nyquist, DC excluded) is refined by fitting a parabola to
    the log magnitudes of it and its two neighbours (Gaussian interpolation).

    Parameters
    ----------
    x : ndarray, shape (n,)
        Finite real signal.
    fs_hz : float
        Sampling rate (Hz).
    band_hz : (float, float), optional
        Search band (Hz).

    Returns
    -------
    float
        Peak frequency (Hz).
    """
    arr = _check_signal(x, "x", min_length=8)
    fs_hz = check_rate(fs_hz, "fs_hz")
    lo, hi = _band(fs_hz, band_hz)
    n_pad = 1 << int(np.ceil(np.log2(4 * arr.size)))
    spectrum = np.abs(np.fft.rfft((arr - arr.mean()) * np.hanning(arr.size), n_pad))
    freqs = np.fft.rfftfreq(n_pad, 1.0 / fs_hz)
    in_band = np.flatnonzero((freqs >= lo) & (freqs <= hi) & (freqs > 0))
    if in_band.size == 0:
        raise ValueError(f"band_hz {band_hz} contains no frequency bin at fs_hz={fs_hz}")
    k = int(in_band[np.argmax(spectrum[in_band])])
    if spectrum[k] == 0.0:
        raise ValueError("x has no spectral content in the band (all-zero spectrum)")
    if 0 < k < spectrum.size - 1:
        a, b, c = np.log(np.maximum(spectrum[k - 1 : k + 2], _LOG_FLOOR))
        denom = a - 2.0 * b + c
        delta = 0.5 * (a - c) / denom if denom < 0 else 0.0
        return float((k + delta) * fs_hz / n_pad)
    return float(freqs[k])


def amplitude_at(x: np.ndarray, fs_hz: float, frequency_hz: float) -> float:
    """Amplitude of the sinusoidal component of ``x`` at one frequency (signal unit).

    The Hann-windowed DTFT of the mean-removed signal evaluated at ``frequency_hz`` (not at the
    nearest FFT bin, so there is no scalloping loss), times ``2 / sum(window)``: a sinusoid
    ``A sin(2 pi f t + phi)`` whose frequency is at least a few cycles per record from 0 and
    Nyquist gives ``A`` (to within its leakage onto itself, < 1e-3 relative for >= 4 cycles).

    Parameters
    ----------
    x : ndarray, shape (n,)
        Finite real signal, n >= 8.
    fs_hz : float
        Sampling rate (Hz).
    frequency_hz : float
        In (0, fs/2) Hz.

    Returns
    -------
    float
        Amplitude (unit of ``x``).
    """
    arr = _check_signal(x, "x", min_length=8)
    fs_hz = check_rate(fs_hz, "fs_hz")
    f = float(frequency_hz)
    if not (0.0 < f < 0.5 * fs_hz):
        raise ValueError(f"frequency_hz must be in (0, {0.5 * fs_hz:g}) Hz, got {frequency_hz}")
    w = np.hanning(arr.size)
    phase = np.exp(-2j * np.pi * f / fs_hz * np.arange(arr.size))
    return float(2.0 * np.abs(np.dot((arr - arr.mean()) * w, phase)) / w.sum())


@dataclass(frozen=True)
class ImfScreening:
    """Outcome of the IMF screening for the corrugation component.

    Attributes
    ----------
    dominant_frequencies_hz : ndarray, shape (k,)
        Spectral-peak frequency of each IMF (Hz); NaN for an all-zero IMF.
    correlations : ndarray, shape (k,)
        Correlation coefficient of each IMF with the signal.
    energies : ndarray, shape (k,)
        Sum of squares of each IMF (signal unit^2).
    selected : ndarray of bool, shape (k,)
        IMFs summed into the high-frequency reconstruction.
    corrugation_imf : int
        Index of the selected IMF with the largest energy.
    band_hz : (float, float)
        Frequency band used (Hz).
    """

    dominant_frequencies_hz: np.ndarray
    correlations: np.ndarray
    energies: np.ndarray
    selected: np.ndarray
    corrugation_imf: int
    band_hz: tuple[float, float]


def screen_imfs(
    imfs: np.ndarray,
    signal: np.ndarray,
    fs_hz: float,
    band_hz: tuple[float, float],
    correlation_ratio: float = 10.0,
) -> ImfScreening:
    """Select the IMFs that carry the corrugation excitation.

    Parameters
    ----------
    imfs : ndarray, shape (k, n)
        IMFs (no residue), high to low frequency.
    signal : ndarray, shape (n,)
        The decomposed signal.
    fs_hz : float
        Sampling rate (Hz).
    band_hz : (float, float)
        Corrugation frequency band (Hz), e.g. from speed and wavelength range.
    correlation_ratio : float
        An in-band IMF is kept when its correlation is >= max in-band correlation / ratio.

    Returns
    -------
    ImfScreening

    Raises
    ------
    ValueError
        If no IMF has its dominant frequency inside ``band_hz``.
    """
    imfs = np.asarray(imfs, dtype=np.float64)
    sig = _check_signal(signal, "signal", min_length=8)
    if imfs.ndim != 2 or imfs.shape[1] != sig.size:
        raise ValueError(f"imfs must have shape (k, {sig.size}), got {imfs.shape}")
    fs_hz = check_rate(fs_hz, "fs_hz")
    correlation_ratio = check_positive(correlation_ratio, "correlation_ratio", "")
    lo, hi = _band(fs_hz, band_hz)
    k = imfs.shape[0]
    freqs = np.full(k, np.nan)
    corr = np.zeros(k)
    energy = np.einsum("ij,ij->i", imfs, imfs)
    sig_c = sig - sig.mean()
    sig_norm = np.sqrt(sig_c @ sig_c)
    for i in range(k):
        imf_c = imfs[i] - imfs[i].mean()
        norm = np.sqrt(imf_c @ imf_c)
        if norm == 0.0 or sig_norm == 0.0:
            continue
        freqs[i] = main_frequency(imfs[i], fs_hz)
        corr[i] = (imf_c @ sig_c) / (norm * sig_norm)
    in_band = np.isfinite(freqs) & (freqs >= lo) & (freqs <= hi)
    if not np.any(in_band):
        raise ValueError(
            f"no IMF has its dominant frequency in the corrugation band {lo:.1f}-{hi:.1f} Hz "
            f"(IMF frequencies {np.round(freqs, 1).tolist()} Hz)"
        )
    threshold = np.max(np.abs(corr[in_band])) / correlation_ratio
    selected = in_band & (np.abs(corr) >= threshold)
    candidates = np.flatnonzero(selected)
    corrugation_imf = int(candidates[np.argmax(energy[candidates])])
    return ImfScreening(freqs, corr, energy, selected, corrugation_imf, (lo, hi))


def bispectral_features(bispec: Bispectrum | np.ndarray) -> np.ndarray:
    """H1..H9 of seed 000 Table 6 (see the module docstring for the exact formulas).

    Parameters
    ----------
    bispec : Bispectrum or ndarray, shape (m, m)
        Bispectrum with DC in row/column 0 (as :func:`rail_features.bispectrum.bispectrum`
        returns); complex or magnitude.

    Returns
    -------
    ndarray, shape (9,)
        H1..H9.
    """
    b = bispec.b if isinstance(bispec, Bispectrum) else np.asarray(bispec)
    if b.ndim != 2 or b.shape[0] != b.shape[1] or b.shape[0] < 3:
        raise ValueError(f"bispectrum must be a square matrix of at least 3x3, got shape {b.shape}")
    mag = np.abs(b[1:, 1:])
    if not np.all(np.isfinite(mag)):
        raise ValueError("bispectrum contains NaN or inf")
    q = mag.shape[0]
    i = np.arange(1, q + 1, dtype=np.float64)
    log_mag = np.log(np.maximum(mag, _LOG_FLOOR))
    diag = np.diagonal(mag)
    log_diag = np.diagonal(log_mag)
    h = np.empty(9)
    h[0] = mag.sum() / q**2
    h[1] = log_mag.sum()
    h[2] = log_diag.sum()
    h[3] = (i * log_diag).sum()
    h[4] = ((i - h[3]) ** 2 * log_diag).sum()
    root = np.sqrt(np.maximum(i[:, None] ** 2 - i[None, :] ** 2, 0.0))  # real terms, j <= i
    h[5] = (root.sum(axis=1) * diag).sum()
    for n in (1, 2, 3):
        power = mag**n
        total = power.sum()
        if total == 0.0:
            h[5 + n] = 0.0
            continue
        p = power / total
        nz = p > 0
        h[5 + n] = -(p[nz] * np.log(p[nz])).sum()
    return h


def depth_characteristic_index(h: np.ndarray) -> float:
    """DCI = sqrt(sum_k H_k^2) (seed 000 Eq. 14) of the nine features ``h`` (shape (9,))."""
    h = np.asarray(h, dtype=np.float64)
    if h.shape != (9,):
        raise ValueError(f"h must hold H1..H9, shape (9,), got {h.shape}")
    return float(np.sqrt(np.sum(h**2)))


@dataclass(frozen=True)
class CorrugationIndices:
    """Corrugation features of one window.

    Attributes
    ----------
    speed_mps : float
        Vehicle speed (m/s).
    main_frequency_hz : float
        f_m of the high-frequency reconstruction (Hz).
    wavelength_m : float
        ``speed_mps / main_frequency_hz`` (m).
    h : ndarray, shape (9,)
        H1..H9 (Table 6).
    dci : float
        Eq. 14.
    dci_relative : float or None
        ``sqrt(mean((h / h_ref)^2))`` against a normal-condition reference, else None.
    amplitude_mps2 : float
        Amplitude of the measured window at ``main_frequency_hz`` (:func:`amplitude_at`;
        signal unit, m/s^2 for accelerations).
    screening : ImfScreening
    high_frequency_signal : ndarray, shape (n,)
        Sum of the selected IMFs (signal unit).
    eemd_trials : int
    eemd_noise_std : float
        As a fraction of the signal std.
    """

    speed_mps: float
    main_frequency_hz: float
    wavelength_m: float
    h: np.ndarray
    dci: float
    dci_relative: float | None
    amplitude_mps2: float
    screening: ImfScreening
    high_frequency_signal: np.ndarray
    eemd_trials: int
    eemd_noise_std: float

    @property
    def wavelength_mm(self) -> float:
        """Wavelength in mm (seed 000's unit)."""
        return 1000.0 * self.wavelength_m

    @property
    def speed_kmh(self) -> float:
        """Speed in km/h (seed 000's unit)."""
        return 3.6 * self.speed_mps


def corrugation_indices(
    signal: np.ndarray,
    fs_hz: float,
    speed_mps: float,
    wavelength_range_m: tuple[float, float] = (0.03, 0.5),
    trials: int | None = None,
    noise_std: float | None = None,
    seed: int = 0,
    max_imfs: int = 6,
    correlation_ratio: float = 10.0,
    nfft: int = 256,
    overlap: float = 0.5,
    bispectrum_scaling: str = "dft",
    reference_signal: np.ndarray | None = None,
    reference_h: np.ndarray | None = None,
    parallel: bool = False,
) -> CorrugationIndices:
    """Corrugation wavelength and depth features of a vertical axle-box acceleration window.

    Parameters
    ----------
    signal : ndarray, shape (n,)
        Vertical wheelset (axle-box) acceleration (m/s^2), ``n >= max(nfft, 64)``.
    fs_hz : float
        Sampling rate (Hz).
    speed_mps : float
        Vehicle speed over the window (m/s), > 0.
    wavelength_range_m : (float, float)
        Corrugation wavelengths searched (m); sets the band ``speed / wavelength``.
    trials, noise_std : int, float, optional
        EEMD ensemble size and noise (fraction of std); None selects them automatically.
    seed : int
        EEMD noise seed.
    max_imfs : int
        IMFs decomposed (the high-frequency ones are what matters).
    correlation_ratio : float
        IMF screening threshold, see :func:`screen_imfs`.
    nfft, overlap : int, float
        Bispectrum segment length (samples) and overlap fraction.
    bispectrum_scaling : {"dft", "amplitude"}
        Fourier normalisation of the bispectrum (module docstring); H2..H5 and DCI depend on it.
    reference_signal : ndarray, optional
        Normal-condition window (same fs, speed) for ``dci_relative``.
    reference_h : ndarray, shape (9,), optional
        Normal-condition H1..H9 instead of ``reference_signal``.
    parallel : bool
        Parallel EEMD trials (identical output).

    Returns
    -------
    CorrugationIndices
    """
    sig = _check_signal(signal, "signal", min_length=max(_MIN_SAMPLES, int(nfft)))
    fs_hz = check_rate(fs_hz, "fs_hz")
    speed_mps = check_positive(speed_mps, "speed_mps", "m/s")
    lam_lo, lam_hi = (float(v) for v in wavelength_range_m)
    if not (0 < lam_lo < lam_hi and np.isfinite(lam_hi)):
        raise ValueError(f"wavelength_range_m must be (short, long) with 0 < short < long m, got {wavelength_range_m}")
    if reference_signal is not None and reference_h is not None:
        raise ValueError("give either reference_signal or reference_h, not both")
    band = (speed_mps / lam_hi, min(speed_mps / lam_lo, 0.45 * fs_hz))
    if band[0] >= band[1]:
        raise ValueError(
            f"corrugation band {band[0]:.1f}-{band[1]:.1f} Hz is empty at speed {speed_mps} m/s and "
            f"fs {fs_hz} Hz; widen wavelength_range_m or raise the sampling rate"
        )
    dec = eemd(sig, trials=trials, noise_std=noise_std, seed=seed, max_imfs=max_imfs, parallel=parallel)
    screening = screen_imfs(dec.imfs, sig, fs_hz, band, correlation_ratio)
    high = dec.imfs[screening.selected].sum(axis=0)
    f_m = main_frequency(high, fs_hz, band)
    h = bispectral_features(bispectrum(high, fs_hz, nfft=nfft, overlap=overlap, scaling=bispectrum_scaling))
    dci_rel = None
    if reference_signal is not None:
        ref = corrugation_indices(
            reference_signal, fs_hz, speed_mps, wavelength_range_m, trials=dec.trials,
            noise_std=dec.noise_std, seed=seed, max_imfs=max_imfs,
            correlation_ratio=correlation_ratio, nfft=nfft, overlap=overlap,
            bispectrum_scaling=bispectrum_scaling, parallel=parallel,
        )
        reference_h = ref.h
    if reference_h is not None:
        ref_h = np.asarray(reference_h, dtype=np.float64)
        if ref_h.shape != (9,) or not np.all(np.isfinite(ref_h)) or np.any(ref_h == 0):
            raise ValueError(f"reference_h must be 9 finite non-zero values H1..H9, got {reference_h!r}")
        dci_rel = float(np.sqrt(np.mean((h / ref_h) ** 2)))
    return CorrugationIndices(
        speed_mps=speed_mps,
        main_frequency_hz=f_m,
        wavelength_m=speed_mps / f_m,
        h=h,
        dci=depth_characteristic_index(h),
        dci_relative=dci_rel,
        amplitude_mps2=amplitude_at(sig, fs_hz, f_m),
        screening=screening,
        high_frequency_signal=high,
        eemd_trials=dec.trials,
        eemd_noise_std=dec.noise_std,
    )


def fea1(signal: np.ndarray, fs_hz: float, speed_mps: float, **kwargs) -> tuple[list[str], np.ndarray]:
    """Feature vector FEA1 = [V, lambda, H1..H9] of one window (seed 000 §4.1), plus the
    amplitude at the main frequency (this project's addition, see the module docstring).

    Parameters
    ----------
    signal, fs_hz, speed_mps
        As :func:`corrugation_indices` (m/s^2, Hz, m/s).
    **kwargs
        Passed to :func:`corrugation_indices` (its named keywords only).

    Returns
    -------
    names : list of str, length 12
        ``['speed_mps', 'wavelength_m', 'H1', ..., 'H9', 'amplitude_mps2']``.
    values : ndarray, shape (12,)
    """
    ind = corrugation_indices(signal, fs_hz, speed_mps, **kwargs)
    values = np.concatenate([[ind.speed_mps, ind.wavelength_m], ind.h, [ind.amplitude_mps2]])
    return list(FEA1_NAMES), values
