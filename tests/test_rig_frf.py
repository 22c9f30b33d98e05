"""The default rig measured like the paper's (issue: the rig's 'done when' figures)."""
import numpy as np

from sim.measure import bandwidth_hz


def test_unit_gain_at_1hz(default_frf):
    assert np.all(np.abs(np.abs(default_frf.response[:, 0]) - 1.0) < 0.05)
    assert default_frf.freqs_hz[0] == 1.0 and default_frf.freqs_hz[-1] == 500.0
    assert default_frf.freqs_hz.size >= 60


def test_small_signal_bandwidth_near_50hz(default_frf):
    bw = bandwidth_hz(default_frf.freqs_hz, default_frf.response[0])
    assert 35.0 <= bw <= 70.0


def test_responses_differ_clearly_with_amplitude(default_frf):
    f = default_frf.freqs_hz
    band = (f >= 20) & (f <= 200)
    mag = 20 * np.log10(np.abs(default_frf.response))
    ph = np.degrees(np.unwrap(np.angle(default_frf.response), axis=1))
    assert np.max((mag.max(0) - mag.min(0))[band]) >= 3.0
    assert np.max((ph.max(0) - ph.min(0))[band]) >= 20.0


def test_phase_at_100hz_falls_with_amplitude(default_frf):
    f = default_frf.freqs_hz
    ph = np.unwrap(np.angle(default_frf.response), axis=1)
    at100 = [np.interp(np.log(100.0), np.log(f), row) for row in ph]
    assert np.all(np.diff(at100) < 0)


def test_larger_amplitudes_larger_peaks_sharper_phase_drop(default_frf):
    """Sec. III: 'the larger input amplitude ranges correspond to larger magnitude peaks and
    sharper phase drops'.  Out of the overlapped spool's null the loop gain rises, so the
    analog loop's resonant peak grows with amplitude, and the phase above it falls faster."""
    f = default_frf.freqs_hz
    mag = 20 * np.log10(np.abs(default_frf.response))
    ph = np.unwrap(np.angle(default_frf.response), axis=1)
    peaks_db = mag.max(axis=1)
    assert np.all(np.diff(peaks_db) > 0)
    assert peaks_db[-1] - peaks_db[0] >= 0.5
    ph150 = [np.interp(np.log(150.0), np.log(f), row) for row in ph]
    assert np.all(np.diff(ph150) < 0)
