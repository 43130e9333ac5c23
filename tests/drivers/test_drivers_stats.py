"""Statistics of the random driver models: the blind driver's coverage, the tremor's spectrum."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hilbench.drivers import DriverView, Limits, make_driver
from hilbench.drivers.blind import sample_ellipse

LIMITS = Limits(v_max=0.54, w_max=1.0)
RINGS, SECTORS = 5, 5  # 25 equal-area cells -> 24 degrees of freedom (even: exact p-value)
ALPHA = 1e-3  # generous: a correct sampler fails one seed in a thousand


def chi2_sf_even(x: float, dof: int) -> float:
    """Chi-square survival function for an even number of degrees of freedom (exact)."""
    assert dof % 2 == 0
    half = x / 2.0
    term, total = 1.0, 1.0
    for i in range(1, dof // 2):
        term *= half / i
        total += term
    return math.exp(-half) * total


def equal_area_cell(v: np.ndarray, w: np.ndarray, limits: Limits) -> np.ndarray:
    """Cell index of each demand: rings of equal area times equal angular sectors.

    The map (v/v_max, w/w_max) takes the ellipse onto the unit disc and scales every area
    by the same factor, so equal-area cells of the disc are equal-area cells of the ellipse.
    """
    a, b = v / limits.v_max, w / limits.w_max
    ring = np.minimum((np.hypot(a, b) ** 2 * RINGS).astype(int), RINGS - 1)
    sector = np.minimum(((np.arctan2(b, a) % (2 * np.pi)) / (2 * np.pi) * SECTORS).astype(int),
                        SECTORS - 1)
    return ring * SECTORS + sector


def uniformity_p_value(v: np.ndarray, w: np.ndarray, limits: Limits) -> float:
    """Pearson chi-square goodness of fit of the demands to the uniform law on the ellipse."""
    counts = np.bincount(equal_area_cell(v, w, limits), minlength=RINGS * SECTORS)
    expected = len(v) / (RINGS * SECTORS)
    statistic = float(((counts - expected) ** 2 / expected).sum())
    return chi2_sf_even(statistic, RINGS * SECTORS - 1)


def blind_draws(seed: int, duration: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Query a blind driver every 20 ms; return its distinct holds and when each started."""
    driver = make_driver({"model": "blind"}, seed=seed, limits=LIMITS)
    starts, vs, ws = [], [], []
    last = None
    for k in range(int(duration / 0.02)):
        t = k * 0.02
        demand = driver.demand(DriverView(t, 0.0, 0.0, 0.0, 0.0, 0.0, ()))
        assert LIMITS.contains(*demand)
        if demand != last:
            starts.append(t)
            vs.append(demand[0])
            ws.append(demand[1])
            last = demand
    return np.array(starts), np.array(vs), np.array(ws)


def test_chi2_helper_matches_known_quantiles() -> None:
    # Textbook values: the 0.05 and 0.001 upper quantiles of chi-square with 24 dof.
    assert chi2_sf_even(36.415, 24) == pytest.approx(0.05, abs=5e-4)
    assert chi2_sf_even(51.179, 24) == pytest.approx(0.001, abs=2e-5)


def test_blind_driver_covers_the_ellipse_evenly() -> None:
    _, v, w = blind_draws(seed=20260613, duration=4000.0)
    assert len(v) > 2500
    assert np.all((v / LIMITS.v_max) ** 2 + (w / LIMITS.w_max) ** 2 <= 1.0)
    assert uniformity_p_value(v, w, LIMITS) > ALPHA
    # Both halves of each axis are used: it drives backwards and turns both ways.
    assert 0.45 < np.mean(v > 0) < 0.55 and 0.45 < np.mean(w > 0) < 0.55


def test_biased_samplers_fail_the_same_check() -> None:
    rng = np.random.default_rng(20260613)
    n = 3000
    # A uniform radius (the classic mistake) crowds the centre.
    r, phi = rng.random(n), 2 * np.pi * rng.random(n)
    assert uniformity_p_value(LIMITS.v_max * r * np.cos(phi), LIMITS.w_max * r * np.sin(phi),
                              LIMITS) < ALPHA
    # Area-uniform but a mild preference for forward demands (60 % instead of 50 %).
    r = np.sqrt(rng.random(n))
    phi = np.where(rng.random(n) < 0.6, rng.uniform(-np.pi / 2, np.pi / 2, n),
                   rng.uniform(np.pi / 2, 3 * np.pi / 2, n))
    assert uniformity_p_value(LIMITS.v_max * r * np.cos(phi), LIMITS.w_max * r * np.sin(phi),
                              LIMITS) < ALPHA


def test_the_sampler_itself_is_uniform_on_a_different_ellipse() -> None:
    limits = Limits(v_max=1.2, w_max=0.3)
    rng = np.random.default_rng(7)
    v, w = np.array([sample_ellipse(rng, limits) for _ in range(5000)]).T
    assert uniformity_p_value(v, w, limits) > ALPHA


def test_blind_hold_times_are_uniform_between_the_bounds() -> None:
    starts, _, _ = blind_draws(seed=11, duration=3000.0)
    holds = np.diff(starts)
    # Holds are seen through the 20 ms query grid, hence the one-step slack.
    assert holds.min() >= 0.5 - 0.02 and holds.max() <= 2.0 + 0.02
    assert holds.mean() == pytest.approx(1.25, abs=0.03)
    # A uniform law on [0.5, 2.0] has standard deviation 1.5 / sqrt(12) = 0.433.
    assert holds.std() == pytest.approx(1.5 / math.sqrt(12), abs=0.03)


def tremor_signal(spec: dict, seconds: float = 20.48) -> tuple[np.ndarray, np.ndarray]:
    driver = make_driver(spec, seed=3, limits=LIMITS)
    n = round(seconds * 50)
    out = np.array(
        [driver.demand(DriverView(k * 0.02, 0.0, 0.0, 0.0, 0.0, 0.0, ())) for k in range(n)]
    )
    return out[:, 0], out[:, 1]


def spectrum_peak(signal: np.ndarray, rate: float = 50.0) -> tuple[float, float]:
    """Frequency (Hz) and amplitude of the strongest non-DC component."""
    centred = signal - signal.mean()
    amplitude = np.abs(np.fft.rfft(centred)) * 2 / len(signal)
    freqs = np.fft.rfftfreq(len(signal), d=1 / rate)
    i = int(np.argmax(amplitude[1:])) + 1
    return float(freqs[i]), float(amplitude[i])


@pytest.mark.parametrize("frequency", [4.0, 5.0, 6.0, 4.7])
def test_tremor_spectrum_peaks_at_its_frequency(frequency: float) -> None:
    spec = {
        "model": "tremor",
        "frequency": frequency,
        "amplitude": 0.2,
        "base": {"model": "keypress", "v_key": 0.27, "timeline": [{"t": 0.0, "keys": "up"}]},
    }
    v, w = tremor_signal(spec)
    bin_width = 50.0 / len(v)
    for signal, full_scale in ((v, LIMITS.v_max), (w, LIMITS.w_max)):
        peak, amplitude = spectrum_peak(signal)
        assert abs(peak - frequency) <= bin_width
        # Leakage spreads an off-bin tone, so the amplitude check is loose.
        assert 0.6 * 0.2 * full_scale < amplitude <= 0.2 * full_scale * 1.01


def test_tremor_on_one_axis_leaves_the_other_alone() -> None:
    spec = {"model": "tremor", "axes": "w", "amplitude": 0.3,
            "base": {"model": "keypress", "v_key": 0.3, "timeline": [{"t": 0.0, "keys": "up"}]}}
    v, w = tremor_signal(spec)
    assert np.ptp(v) == 0.0
    assert spectrum_peak(w)[0] == pytest.approx(5.0, abs=50.0 / len(w))


def test_tremor_over_a_blind_driver_still_peaks_at_its_frequency() -> None:
    spec = {"model": "tremor", "amplitude": 0.15, "base": {"model": "blind"}}
    v, _ = tremor_signal(spec, seconds=81.92)
    # The blind holds put their power at low frequency; look in the tremor band only.
    amplitude = np.abs(np.fft.rfft(v - v.mean()))
    freqs = np.fft.rfftfreq(len(v), d=0.02)
    band = (freqs >= 3.0) & (freqs <= 12.0)
    assert freqs[band][np.argmax(amplitude[band])] == pytest.approx(5.0, abs=0.05)


def test_blind_demands_depend_on_sim_time_not_on_how_often_it_is_asked() -> None:
    fine = make_driver({"model": "blind"}, seed=5, limits=LIMITS)
    coarse = make_driver({"model": "blind"}, seed=5, limits=LIMITS)

    def view(t: float) -> DriverView:
        return DriverView(t, 0.0, 0.0, 0.0, 0.0, 0.0, ())

    at_fine = {k: fine.demand(view(k * 0.02)) for k in range(3000)}
    # Asked every 0.34 s, several holds start and end between calls: it must skip them.
    for k in range(0, 3000, 17):
        assert coarse.demand(view(k * 0.02)) == at_fine[k]


def test_tremor_leaves_a_released_stick_alone_unless_asked() -> None:
    base = {"model": "keypress", "v_key": 0.3,
            "timeline": [{"t": 0.0, "keys": "up"}, {"t": 5.0, "keys": ""}]}
    v, _ = tremor_signal({"model": "tremor", "base": base})
    released = v[round(5.0 / 0.02):]
    assert np.all(released == 0.0)
    assert np.ptp(v[: round(5.0 / 0.02)]) > 0.2 * LIMITS.v_max
    v, _ = tremor_signal({"model": "tremor", "base": base, "while_released": True})
    peak, _ = spectrum_peak(v[round(5.0 / 0.02):])
    assert peak == pytest.approx(5.0, abs=0.1)
