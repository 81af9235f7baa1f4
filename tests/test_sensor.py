"""GNSS sensor model: noise statistics, Gauss-Markov bias, dropouts, outages, gaps, outliers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.world.sensor import GnssFix, GnssSensor, SensorConfig

R_TRUE = np.array([6.628e6, 0.0, 0.0])
V_TRUE = np.array([0.0, 4.8e3, 6.1e3])


def _run(config: SensorConfig, n: int, seed: int = 7) -> tuple[GnssSensor, np.ndarray]:
    sensor = GnssSensor(config, seed=seed)
    dt = config.fix_interval
    z = np.array([sensor.measure(k * dt, R_TRUE, V_TRUE).z for k in range(n)])
    return sensor, z


def test_defaults_are_onboard_gnss_values():
    cfg = SensorConfig()
    assert cfg.position_sigma == (1.0, 1.0, 1.0)
    assert cfg.velocity_sigma == (0.01, 0.01, 0.01)
    np.testing.assert_allclose(cfg.sigma, [1, 1, 1, 0.01, 0.01, 0.01])


@pytest.mark.parametrize(
    "field, value",
    [
        ("fix_interval", 0.0),
        ("position_sigma", -1.0),
        ("velocity_sigma", (0.01, 0.01)),
        ("dropout_probability", 1.5),
        ("outlier_probability", -0.1),
        ("bias_correlation_time", math.inf),
        ("outlier_position_magnitude", math.nan),
        ("scheduled_gaps", ((100.0, 50.0),)),
    ],
)
def test_invalid_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        SensorConfig(**{field: value})


def test_white_noise_statistics_match_the_configured_per_axis_sigmas():
    cfg = SensorConfig(position_sigma=(1.0, 2.0, 3.0), velocity_sigma=0.05)
    _, z = _run(cfg, 4000)
    err = z - np.concatenate([R_TRUE, V_TRUE])
    # 4000 samples: the sample std is within ~2.2 % (2 sigma) of the true one.
    np.testing.assert_allclose(err.std(axis=0), [1, 2, 3, 0.05, 0.05, 0.05], rtol=0.05)
    np.testing.assert_allclose(err.mean(axis=0) / np.array([1, 2, 3, 0.05, 0.05, 0.05]), 0.0, atol=0.06)


def test_same_seed_reproduces_and_other_seed_differs():
    cfg = SensorConfig(dropout_probability=0.1, outlier_probability=0.05)
    _, a = _run(cfg, 200, seed=3)
    _, b = _run(cfg, 200, seed=3)
    _, c = _run(cfg, 200, seed=4)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(np.nan_to_num(a), np.nan_to_num(c))


def test_no_white_noise_returns_truth_and_zero_sigma():
    _, z = _run(SensorConfig(white_noise=False), 5)
    np.testing.assert_array_equal(z, np.tile(np.concatenate([R_TRUE, V_TRUE]), (5, 1)))
    np.testing.assert_array_equal(SensorConfig(white_noise=False).sigma, np.zeros(6))


def test_gauss_markov_bias_has_stationary_sigma_and_correlation_time():
    tau = 100.0
    cfg = SensorConfig(
        fix_interval=10.0,
        white_noise=False,
        bias=True,
        position_bias_sigma=2.0,
        velocity_bias_sigma=0.02,
        bias_correlation_time=tau,
    )
    sensor, z = _run(cfg, 20000)
    b = (z - np.concatenate([R_TRUE, V_TRUE]))[:, 0]
    assert b.std() == pytest.approx(2.0, rel=0.1)
    lag = int(tau / cfg.fix_interval)
    rho = np.corrcoef(b[:-lag], b[lag:])[0, 1]
    assert rho == pytest.approx(math.exp(-1.0), abs=0.05)
    # The reported sigma covers white noise (off here) and bias.
    np.testing.assert_allclose(cfg.sigma, [2, 2, 2, 0.02, 0.02, 0.02])
    np.testing.assert_allclose(sensor.bias, z[-1] - np.concatenate([R_TRUE, V_TRUE]))


def test_random_dropouts_are_nan_at_the_configured_rate():
    sensor, z = _run(SensorConfig(dropout_probability=0.2), 5000)
    missing = np.isnan(z).all(axis=1)
    assert np.isnan(z).any(axis=1).sum() == missing.sum()  # a dropout removes the whole fix
    assert missing.mean() == pytest.approx(0.2, abs=0.02)
    assert sensor.counters.dropouts == missing.sum()
    assert sensor.counters.delivered == 5000 - missing.sum()


def test_random_outages_have_the_configured_mean_length():
    cfg = SensorConfig(fix_interval=10.0, outage_probability=0.006, mean_outage_duration=300.0)
    _, z = _run(cfg, 40000)
    missing = np.isnan(z[:, 0]).astype(int)
    starts = np.flatnonzero(np.diff(missing) == 1)
    ends = np.flatnonzero(np.diff(missing) == -1)
    lengths = (ends[: len(starts)] - starts[: len(ends)]) * cfg.fix_interval
    assert len(lengths) > 150
    # Exponential lengths, rounded to whole fix intervals: mean about 300 s + 5 s; the sample mean of
    # n exponential draws has a relative sigma of 1/sqrt(n) (< 8 % here), so 20 % is a 2.5-sigma bound.
    assert lengths.mean() == pytest.approx(305.0, rel=0.20)


def test_scheduled_gap_removes_exactly_the_fixes_inside_it():
    cfg = SensorConfig(fix_interval=10.0, scheduled_gaps=((600.0, 1200.0),))
    sensor, z = _run(cfg, 300)
    t = np.arange(300) * 10.0
    inside = (t >= 600.0) & (t <= 1200.0)
    np.testing.assert_array_equal(np.isnan(z[:, 0]), inside)
    assert sensor.counters.scheduled_gap_fixes == inside.sum() == 61


def test_outliers_jump_by_the_configured_magnitude():
    cfg = SensorConfig(
        white_noise=False, outlier_probability=0.05, outlier_position_magnitude=1000.0, outlier_velocity_magnitude=2.0
    )
    sensor, z = _run(cfg, 4000)
    err = z - np.concatenate([R_TRUE, V_TRUE])
    jumped = np.linalg.norm(err[:, :3], axis=1) > 1.0
    assert sensor.counters.outliers == jumped.sum()
    assert jumped.mean() == pytest.approx(0.05, abs=0.01)
    np.testing.assert_allclose(np.linalg.norm(err[jumped, :3], axis=1), 1000.0, rtol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(err[jumped, 3:], axis=1), 2.0, rtol=1e-9)
    assert len(sensor.counters.outlier_times) == jumped.sum()


def test_fix_times_and_fix_fields():
    sensor = GnssSensor(SensorConfig(fix_interval=5.0), seed=1)
    np.testing.assert_allclose(sensor.fix_times(100.0, 120.0), [100, 105, 110, 115, 120])
    fix = sensor.measure(3.0, R_TRUE, V_TRUE)
    assert isinstance(fix, GnssFix) and fix.t == 3.0 and fix.available
    assert fix.z.shape == (6,) and fix.sigma.shape == (6,)
