//! What the benches share: the full effects chain they all measure.

use actemu_core::*;

/// Every command-path stage on (deadband, bias, position limits, rate
/// limit, a 2-tick transport delay with room for 2 more, stops, sensor noise
/// and quantization on δ, a command timeout): the "full chain" of the
/// bench tables.
pub fn full_chain(i: usize) -> ChannelConfig {
    ChannelConfig {
        deadband: Some(Deadband { width_rad: 1e-4 }),
        bias_rad: 1e-3,
        position_limits: Some(PositionLimits {
            min_rad: -0.3,
            max_rad: 0.3,
        }),
        rate_limit: Some(RateLimit {
            up_rad_s: 2.0,
            down_rad_s: 1.5,
        }),
        delay: TransportDelay {
            ticks: 2,
            max_extra_ticks: 2,
        },
        stops: Some(Stops {
            min_rad: -0.25,
            max_rad: 0.25,
        }),
        sensor: Sensor {
            delta: SensorStage {
                bias: 0.0,
                noise_std: 1e-4,
                quantum: 1e-5,
            },
            ..Default::default()
        },
        timeout: Some(CommandTimeout {
            after_s: 0.05,
            action: TimeoutAction::Hold,
        }),
        name: format!("ch{i}"),
        ..Default::default()
    }
}

/// [`full_chain`] without the sensor noise on δ (its Gaussian draws are
/// libm's `ln`, `sqrt` and `sincos`, the costliest stage).
#[allow(dead_code)] // used by plant_step only
pub fn full_chain_quiet(i: usize) -> ChannelConfig {
    let mut c = full_chain(i);
    c.sensor.delta.noise_std = 0.0;
    c
}
