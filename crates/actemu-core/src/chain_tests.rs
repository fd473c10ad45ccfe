//! Tests of every effects-chain stage, every failure and its clearing, the
//! timeout actions, the stage order, determinism and the latency contract.

use crate::testing::servo_with_float;
use crate::*;

const DT: f64 = 1e-3;

fn rig(cfg: ChannelConfig) -> Rig {
    RigBuilder::new(DT)
        .seed(42)
        .channel(cfg, servo_with_float(DT, 60.0))
        .build()
        .unwrap()
}

/// Drives channel 0 with `cmd` (a fresh command every tick) and TL `load` for `n` ticks.
struct Driver {
    frame: InputFrame,
    seq: u64,
}

impl Driver {
    fn new() -> Driver {
        Driver {
            frame: InputFrame::new(1),
            seq: 0,
        }
    }
    fn tick(&mut self, rig: &mut Rig, cmd: f64, load: f64) -> ChannelStatus {
        self.seq += 1;
        self.frame.set_cmd(0, cmd, self.seq, self.seq);
        self.frame.set_load(0, load, self.seq, self.seq);
        rig.step(&self.frame)[0]
    }
    fn run(&mut self, rig: &mut Rig, cmd: f64, n: usize) -> Vec<ChannelStatus> {
        (0..n).map(|_| self.tick(rig, cmd, 0.0)).collect()
    }
    /// A tick with no fresh command (the frame keeps the last sample).
    fn idle(&mut self, rig: &mut Rig) -> ChannelStatus {
        rig.step(&self.frame)[0]
    }
}

#[test]
fn nan_and_inf_commands_are_rejected_and_the_last_valid_one_held() {
    let mut r = rig(ChannelConfig::default());
    let mut d = Driver::new();
    d.run(&mut r, 0.1, 5);
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let s = d.tick(&mut r, bad, 0.0);
        assert!(s.flags.contains(Flags::REJECTED));
        assert_eq!(s.cmd_applied, 0.1);
        assert!(s.delta.is_finite());
    }
    let s = d.tick(&mut r, 0.2, 0.0);
    assert!(!s.flags.contains(Flags::REJECTED));
    assert_eq!(s.cmd_applied, 0.2);
    assert_eq!(r.counters(0).unwrap().rejected_cmds, 3);
}

#[test]
fn non_finite_load_torque_is_rejected_and_held() {
    let mut r = rig(ChannelConfig::default());
    let mut d = Driver::new();
    d.tick(&mut r, 0.0, 3.0);
    let s = d.tick(&mut r, 0.0, f64::NAN);
    assert!(s.flags.contains(Flags::REJECTED));
    assert_eq!(s.load_torque, 3.0);
    assert_eq!(r.counters(0).unwrap().rejected_loads, 1);
}

#[test]
fn deadband_zeroes_inside_and_shifts_outside() {
    let mut r = rig(ChannelConfig {
        deadband: Some(Deadband { width_rad: 0.02 }),
        ..Default::default()
    });
    let mut d = Driver::new();
    assert_eq!(d.tick(&mut r, 0.009, 0.0).cmd_applied, 0.0);
    assert_eq!(d.tick(&mut r, -0.009, 0.0).cmd_applied, 0.0);
    assert!((d.tick(&mut r, 0.05, 0.0).cmd_applied - 0.04).abs() < 1e-15);
    assert!((d.tick(&mut r, -0.05, 0.0).cmd_applied + 0.04).abs() < 1e-15);
}

#[test]
fn hysteresis_moves_only_after_half_the_width_of_reversal() {
    let mut r = rig(ChannelConfig {
        hysteresis: Some(Hysteresis { width_rad: 0.02 }),
        ..Default::default()
    });
    let mut d = Driver::new();
    assert!((d.tick(&mut r, 0.1, 0.0).cmd_applied - 0.09).abs() < 1e-15);
    // Reversal by less than half the width: no motion.
    assert!((d.tick(&mut r, 0.095, 0.0).cmd_applied - 0.09).abs() < 1e-15);
    // Reversal beyond it: follows at width/2 behind.
    assert!((d.tick(&mut r, 0.05, 0.0).cmd_applied - 0.06).abs() < 1e-15);
}

#[test]
fn bias_is_added_after_deadband() {
    let mut r = rig(ChannelConfig {
        deadband: Some(Deadband { width_rad: 0.02 }),
        bias_rad: 0.005,
        ..Default::default()
    });
    let mut d = Driver::new();
    // Inside the deadband the command is 0, then the bias is added.
    assert_eq!(d.tick(&mut r, 0.001, 0.0).cmd_applied, 0.005);
}

#[test]
fn position_limits_clip_and_flag() {
    let mut r = rig(ChannelConfig {
        position_limits: Some(PositionLimits {
            min_rad: -0.2,
            max_rad: 0.3,
        }),
        bias_rad: 0.05,
        ..Default::default()
    });
    let mut d = Driver::new();
    let s = d.tick(&mut r, 0.29, 0.0);
    assert_eq!(s.cmd_applied, 0.3);
    assert!(s.flags.contains(Flags::POSITION_LIMITED));
    let s = d.tick(&mut r, -1.0, 0.0);
    assert_eq!(s.cmd_applied, -0.2);
    let s = d.tick(&mut r, 0.0, 0.0);
    assert!(!s.flags.contains(Flags::POSITION_LIMITED));
}

#[test]
fn asymmetric_rate_limit_slews_at_each_rate() {
    let mut r = rig(ChannelConfig {
        rate_limit: Some(RateLimit {
            up_rad_s: 2.0,
            down_rad_s: 1.0,
        }),
        ..Default::default()
    });
    let mut d = Driver::new();
    let s = d.run(&mut r, 1.0, 100);
    assert!(s.iter().all(|s| s.flags.contains(Flags::RATE_LIMITED)));
    assert!((s[99].cmd_applied - 0.2).abs() < 1e-12);
    let s = d.run(&mut r, -1.0, 100);
    assert!((s[99].cmd_applied - 0.1).abs() < 1e-12);
    // Within reach of one tick: not limited.
    let s = d.tick(&mut r, 0.1005, 0.0);
    assert!(!s.flags.contains(Flags::RATE_LIMITED));
    assert_eq!(s.cmd_applied, 0.1005);
}

#[test]
fn rate_limiter_after_the_clip_never_winds_up_beyond_travel() {
    let mut r = rig(ChannelConfig {
        position_limits: Some(PositionLimits {
            min_rad: -0.3,
            max_rad: 0.3,
        }),
        rate_limit: Some(RateLimit {
            up_rad_s: 10.0,
            down_rad_s: 10.0,
        }),
        ..Default::default()
    });
    let mut d = Driver::new();
    // A command far beyond travel for a long time.
    let s = d.run(&mut r, 5.0, 500);
    assert_eq!(s[499].cmd_applied, 0.3);
    // On reversal the applied command leaves the limit at the very next tick
    // (JSBSim's rate-limit-then-clip order would sit at 0.3 for ~0.47 s).
    let s = d.tick(&mut r, 0.0, 0.0);
    assert!(
        (s.cmd_applied - (0.3 - 10.0 * DT)).abs() < 1e-12,
        "{}",
        s.cmd_applied
    );
}

#[test]
fn transport_delay_shifts_the_command_by_exactly_its_ticks() {
    let mut r = rig(ChannelConfig {
        delay: TransportDelay {
            ticks: 3,
            max_extra_ticks: 0,
        },
        ..Default::default()
    });
    let mut d = Driver::new();
    let applied: Vec<f64> = (0..6)
        .map(|k| d.tick(&mut r, k as f64 * 0.01, 0.0).cmd_applied)
        .collect();
    assert_eq!(applied[..3], [0.0, 0.0, 0.0]);
    assert_eq!(applied[3..], [0.0, 0.01, 0.02]);
}

#[test]
fn mechanical_stop_clamps_delta_zeroes_rate_and_keeps_the_state_consistent() {
    let mut r = rig(ChannelConfig {
        stops: Some(Stops {
            min_rad: -0.1,
            max_rad: 0.1,
        }),
        ..Default::default()
    });
    let mut d = Driver::new();
    let s = d.run(&mut r, 0.5, 300);
    let last = s[299];
    assert!(last.flags.contains(Flags::SATURATED));
    assert_eq!(
        (last.delta, last.delta_dot, last.delta_ddot),
        (0.1, 0.0, 0.0)
    );
    let x = r.state(0).unwrap();
    assert_eq!(
        (x[1], x[2]),
        (0.1, 0.0),
        "δ and δ̇ written back into the state"
    );
    assert!(s.iter().all(|s| s.delta <= 0.1));
    // No wind-up: commanding back inside travel, δ leaves the stop at once.
    let back = d.run(&mut r, 0.0, 30);
    assert!(!back[29].flags.contains(Flags::SATURATED));
    assert!(back[29].delta < 0.1);
    assert!(back.windows(2).all(|w| w[1].delta <= w[0].delta + 1e-12));
}

#[test]
fn sensor_bias_noise_and_quantization_apply_in_order() {
    let cfg = ChannelConfig {
        sensor: Sensor {
            delta: SensorStage {
                bias: 0.01,
                noise_std: 0.0,
                quantum: 0.004,
            },
            delta_dot: SensorStage {
                bias: 0.0,
                noise_std: 0.5,
                quantum: 0.0,
            },
            delta_ddot: SensorStage::default(),
        },
        ..Default::default()
    };
    let mut r = rig(cfg.clone());
    let mut d = Driver::new();
    let s = d.run(&mut r, 0.0, 2000);
    // δ is 0 (no command): bias 0.01 quantized to 0.012 (0.01/0.004 = 2.5 rounds to 3).
    assert!(s.iter().all(|s| (s.delta - 0.012).abs() < 1e-15));
    let mean: f64 = s.iter().map(|s| s.delta_dot).sum::<f64>() / 2000.0;
    let var: f64 = s.iter().map(|s| (s.delta_dot - mean).powi(2)).sum::<f64>() / 2000.0;
    assert!(
        mean.abs() < 0.05 && (var.sqrt() - 0.5).abs() < 0.05,
        "mean {mean} std {}",
        var.sqrt()
    );
    // Seeded: same seed, same noise; another seed, other noise.
    let again = Driver::new().run(&mut rig(cfg.clone()), 0.0, 2000);
    assert_eq!(s, again);
    let mut other = RigBuilder::new(DT)
        .seed(43)
        .channel(cfg, servo_with_float(DT, 60.0))
        .build()
        .unwrap();
    assert_ne!(s, Driver::new().run(&mut other, 0.0, 2000));
}

fn timeout_cfg(action: TimeoutAction) -> ChannelConfig {
    ChannelConfig {
        rate_limit: Some(RateLimit {
            up_rad_s: 1.0,
            down_rad_s: 1.0,
        }),
        timeout: Some(CommandTimeout {
            after_s: 0.010,
            action,
        }),
        ..Default::default()
    }
}

#[test]
fn timeout_hold_keeps_the_last_command_and_flags_stale() {
    let mut r = rig(timeout_cfg(TimeoutAction::Hold));
    let mut d = Driver::new();
    d.run(&mut r, 0.05, 100);
    let idle: Vec<ChannelStatus> = (0..20).map(|_| d.idle(&mut r)).collect();
    // Fresh at the last driven tick k0; stale from k0 + 10 on, i.e. the 10th idle tick.
    assert!(idle[..9].iter().all(|s| !s.flags.contains(Flags::STALE)));
    assert!(idle[9..].iter().all(|s| s.flags.contains(Flags::STALE)));
    assert!(idle.iter().all(|s| s.cmd_applied == 0.05));
    // A fresh command ends it.
    assert!(!d.tick(&mut r, 0.05, 0.0).flags.contains(Flags::STALE));
    assert_eq!(r.counters(0).unwrap().stale_ticks, 11);
}

#[test]
fn timeout_neutral_goes_to_neutral_at_the_rate_limit() {
    let mut r = rig(timeout_cfg(TimeoutAction::Neutral { position_rad: 0.0 }));
    let mut d = Driver::new();
    d.run(&mut r, 0.05, 100);
    let idle: Vec<ChannelStatus> = (0..100).map(|_| d.idle(&mut r)).collect();
    // Slews down at 1 rad/s from the 10th idle tick: 1 mrad per tick.
    assert!((idle[9].cmd_applied - 0.049).abs() < 1e-12);
    assert!((idle[19].cmd_applied - 0.039).abs() < 1e-12);
    assert!(idle[60..].iter().all(|s| s.cmd_applied == 0.0));
}

#[test]
fn timeout_float_lets_the_load_move_under_torque() {
    let mut r = rig(timeout_cfg(TimeoutAction::Float));
    let mut d = Driver::new();
    d.run(&mut r, 0.0, 50);
    // Stop commanding, apply a hinge load: only the float variant lets it move
    // to TL/k_h = 4/400 = 0.01 rad.
    d.frame.set_load(0, 4.0, 10_000, 10_000);
    let idle: Vec<ChannelStatus> = (0..2000).map(|_| d.idle(&mut r)).collect();
    assert!(idle[1999].flags.contains(Flags::STALE));
    assert!(
        (idle[1999].delta - 0.01).abs() < 1e-4,
        "δ = {}",
        idle[1999].delta
    );
}

#[test]
fn timeout_float_without_float_variant_is_refused_at_build() {
    let mut spec = servo_with_float(DT, 60.0);
    spec.float = None;
    let e = RigBuilder::new(DT)
        .channel(timeout_cfg(TimeoutAction::Float), spec)
        .build()
        .unwrap_err();
    assert!(
        matches!(e, RigBuildError::Config { index: 0, ref source, .. } if source.field == "plant.float")
    );
}

#[test]
fn stuck_latches_last_output_not_zero_and_clears_without_a_jump() {
    // See: JSBSim #119 (stuck must latch the output, not zero it).
    let mut r = rig(ChannelConfig::default());
    let mut d = Driver::new();
    let s = d.run(&mut r, 0.1, 30);
    let before = s[29];
    assert!(before.delta > 0.01 && before.delta_dot.abs() > 0.0);
    r.set_failure(0, Failure::Stuck).unwrap();
    let stuck = d.run(&mut r, -0.2, 50);
    for s in &stuck {
        assert_eq!(
            (s.delta, s.delta_dot, s.delta_ddot),
            (before.delta, 0.0, 0.0)
        );
        assert!(s.flags.contains(Flags::FAILURE));
    }
    r.clear_failure(0, FailureKind::Stuck).unwrap();
    let after = d.tick(&mut r, -0.2, 0.0);
    assert!(!after.flags.contains(Flags::FAILURE));
    // Resumes from rest at the latched δ: one tick moves it by less than ½·δ̈max·dt².
    assert!(
        (after.delta - before.delta).abs() < 1e-3,
        "jump {}",
        after.delta - before.delta
    );
}

#[test]
fn jsbsim_119_stuck_latches_output() {
    let mut r = rig(ChannelConfig::default());
    let mut d = Driver::new();
    d.run(&mut r, 0.2, 500);
    r.set_failure(0, Failure::Stuck).unwrap();
    let s = d.tick(&mut r, 0.0, 0.0);
    assert!(
        (s.delta - 0.2).abs() < 1e-6,
        "latched at 0.2, not 0: {}",
        s.delta
    );
}

#[test]
fn hardover_runs_to_the_stop_at_the_rate_limit_and_clears_smoothly() {
    let mut r = rig(ChannelConfig {
        stops: Some(Stops {
            min_rad: -0.3,
            max_rad: 0.25,
        }),
        rate_limit: Some(RateLimit {
            up_rad_s: 1.0,
            down_rad_s: 1.0,
        }),
        ..Default::default()
    });
    let mut d = Driver::new();
    r.set_failure(0, Failure::Hardover(HardoverDir::Max))
        .unwrap();
    let s = d.run(&mut r, 0.0, 600);
    assert!((s[99].cmd_applied - 0.1).abs() < 1e-12, "at the rate limit");
    assert_eq!(s[599].cmd_applied, 0.25);
    assert!((s[599].delta - 0.25).abs() < 1e-3);
    r.clear_failure(0, FailureKind::Hardover).unwrap();
    let back = d.tick(&mut r, 0.0, 0.0);
    assert!(
        (back.cmd_applied - 0.249).abs() < 1e-12,
        "rate limited back, no command jump"
    );
    assert!((back.delta - s[599].delta).abs() < 1e-3);
    r.set_failure(0, Failure::Hardover(HardoverDir::Min))
        .unwrap();
    let s = d.run(&mut r, 0.0, 1000);
    assert_eq!(s[999].cmd_applied, -0.3);
}

#[test]
fn hardover_without_stops_or_limits_is_refused() {
    let mut r = rig(ChannelConfig::default());
    assert_eq!(
        r.set_failure(0, Failure::Hardover(HardoverDir::Max)),
        Err(FailureError::NoStop { channel: 0 })
    );
}

#[test]
fn float_failure_opens_the_loop_and_clearing_resumes_without_a_jump() {
    let mut r = rig(ChannelConfig::default());
    let mut d = Driver::new();
    d.run(&mut r, 0.0, 50);
    r.set_failure(0, Failure::Float).unwrap();
    let s: Vec<ChannelStatus> = (0..2000).map(|_| d.tick(&mut r, 0.1, 4.0)).collect();
    // The command is ignored; the load settles at TL/k_h.
    assert!((s[1999].delta - 0.01).abs() < 1e-4);
    let x_before = r.state(0).unwrap().to_vec();
    r.clear_failure(0, FailureKind::Float).unwrap();
    assert_eq!(
        r.state(0).unwrap(),
        &x_before[..],
        "clearing never touches the state"
    );
    let after = d.tick(&mut r, 0.1, 4.0);
    assert!((after.delta - s[1999].delta).abs() < 1e-3);
    let settled = d.run(&mut r, 0.1, 1000);
    assert!((settled[999].delta - 0.1).abs() < 0.01);
}

#[test]
fn drift_ramps_from_zero_at_onset_and_clears() {
    let mut r = rig(ChannelConfig::default());
    let mut d = Driver::new();
    d.run(&mut r, 0.0, 10);
    r.set_failure(0, Failure::Drift { rate_rad_s: 0.5 })
        .unwrap();
    let s = d.run(&mut r, 0.0, 101);
    assert_eq!(s[0].cmd_applied, 0.0);
    assert!((s[100].cmd_applied - 0.05).abs() < 1e-12);
    r.clear_failure(0, FailureKind::Drift).unwrap();
    assert_eq!(d.tick(&mut r, 0.0, 0.0).cmd_applied, 0.0);
}

#[test]
fn oscillatory_adds_a_sinusoid_from_zero_at_onset() {
    let mut r = rig(ChannelConfig::default());
    let mut d = Driver::new();
    r.set_failure(
        0,
        Failure::Oscillatory {
            amplitude_rad: 0.02,
            frequency_hz: 10.0,
        },
    )
    .unwrap();
    let s = d.run(&mut r, 0.1, 101);
    assert_eq!(s[0].cmd_applied, 0.1);
    assert!(
        (s[25].cmd_applied - 0.12).abs() < 1e-12,
        "quarter period: peak"
    );
    assert!((s[75].cmd_applied - 0.08).abs() < 1e-12);
    r.clear_failure(0, FailureKind::Oscillatory).unwrap();
    assert_eq!(d.tick(&mut r, 0.1, 0.0).cmd_applied, 0.1);
}

#[test]
fn delayed_adds_latency_within_the_reserved_capacity() {
    let mut r = rig(ChannelConfig {
        delay: TransportDelay {
            ticks: 1,
            max_extra_ticks: 4,
        },
        ..Default::default()
    });
    let mut d = Driver::new();
    r.set_failure(0, Failure::Delayed { extra_ticks: 3 })
        .unwrap();
    let applied: Vec<f64> = (0..8)
        .map(|k| d.tick(&mut r, 0.5 * (k + 1) as f64, 0.0).cmd_applied)
        .collect();
    assert_eq!(applied, [0.0, 0.0, 0.0, 0.0, 0.5, 1.0, 1.5, 2.0]);
    r.clear_failure(0, FailureKind::Delayed).unwrap();
    assert_eq!(d.tick(&mut r, 4.5, 0.0).cmd_applied, 4.0);
    assert_eq!(
        r.set_failure(0, Failure::Delayed { extra_ticks: 5 }),
        Err(FailureError::DelayCapacity {
            channel: 0,
            extra_ticks: 5,
            max: 4
        })
    );
}

#[test]
fn intermittent_dropouts_hold_the_last_applied_command_and_are_seeded() {
    let cfg = ChannelConfig::default();
    let run = |seed: u64| {
        let mut r = RigBuilder::new(DT)
            .seed(seed)
            .channel(cfg.clone(), servo_with_float(DT, 60.0))
            .build()
            .unwrap();
        r.set_failure(
            0,
            Failure::Intermittent {
                start_probability: 0.05,
                min_ticks: 2,
                max_ticks: 5,
            },
        )
        .unwrap();
        let mut d = Driver::new();
        // A ramp within the reach: every tick's command is its own.
        let s: Vec<ChannelStatus> = (0..1000)
            .map(|k| d.tick(&mut r, k as f64 * 1e-3, 0.0))
            .collect();
        (s, r)
    };
    let (s, r) = run(1);
    let drops: Vec<usize> = (0..1000)
        .filter(|&k| s[k].flags.contains(Flags::DROPOUT))
        .collect();
    assert!(drops.len() > 50, "{} drop-out ticks", drops.len());
    for k in 1..1000 {
        if s[k].flags.contains(Flags::DROPOUT) {
            assert_eq!(s[k].cmd_applied, s[k - 1].cmd_applied);
        } else {
            assert_eq!(s[k].cmd_applied, k as f64 * 1e-3);
        }
    }
    let n = r.counters(0).unwrap().dropouts;
    assert!(n >= 10 && drops.len() as u64 >= 2 * n && drops.len() as u64 <= 5 * n);
    assert_eq!(s, run(1).0, "same seed, same drop-outs");
    assert_ne!(s, run(2).0);
}

#[test]
fn scheduled_failures_start_and_end_at_their_triggers() {
    let mut r = rig(ChannelConfig {
        failures: vec![
            ScheduledFailure {
                failure: Failure::Drift { rate_rad_s: 1.0 },
                start: Trigger::Tick(10),
                end: Some(Trigger::TimeS(0.020)),
            },
            ScheduledFailure {
                failure: Failure::Stuck,
                start: Trigger::TimeS(0.030),
                end: None,
            },
        ],
        ..Default::default()
    });
    let mut d = Driver::new();
    let s = d.run(&mut r, 0.0, 40);
    let failing: Vec<usize> = (0..40)
        .filter(|&k| s[k].flags.contains(Flags::FAILURE))
        .collect();
    assert_eq!(failing, (10..20).chain(30..40).collect::<Vec<_>>());
    assert!((s[19].cmd_applied - 0.009).abs() < 1e-12);
    assert_eq!(s[20].cmd_applied, 0.0);
    assert!(s[30..].iter().all(|x| x.delta_dot == 0.0));
}

#[test]
fn failure_commands_from_the_queue_act_at_the_next_tick() {
    let r = rig(ChannelConfig::default());
    let (mut tx, rx) = failure_queue(8);
    let mut ls = Executive::new(r, SchedConfig::new(1_000_000))
        .failures(rx)
        .into_lockstep();
    ls.run(5);
    tx.send(FailureCommand {
        channel: 0,
        action: FailureAction::Set(Failure::Stuck),
    })
    .unwrap();
    assert!(ls.step()[0].flags.contains(Flags::FAILURE));
    tx.send(FailureCommand {
        channel: 9,
        action: FailureAction::ClearAll,
    })
    .unwrap();
    tx.send(FailureCommand {
        channel: 0,
        action: FailureAction::Clear(FailureKind::Stuck),
    })
    .unwrap();
    assert!(!ls.step()[0].flags.contains(Flags::FAILURE));
    assert_eq!(ls.rig().failure_command_errors().0, 1);
}

fn mixed_rig(seed: u64) -> Rig {
    let mut b = RigBuilder::new(DT).seed(seed);
    for i in 0..6 {
        let cfg = ChannelConfig {
            name: format!("ch{i}"),
            rate_limit: Some(RateLimit {
                up_rad_s: 3.0,
                down_rad_s: 2.0,
            }),
            stops: Some(Stops {
                min_rad: -0.2,
                max_rad: 0.2,
            }),
            sensor: Sensor {
                delta: SensorStage {
                    bias: 0.0,
                    noise_std: 1e-4,
                    quantum: 1e-5,
                },
                ..Default::default()
            },
            failures: vec![ScheduledFailure {
                failure: Failure::Intermittent {
                    start_probability: 0.01,
                    min_ticks: 1,
                    max_ticks: 3,
                },
                start: Trigger::Tick(100),
                end: None,
            }],
            ..Default::default()
        };
        let spec = if i % 2 == 0 {
            servo_with_float(DT, 40.0 + i as f64)
        } else {
            crate::testing::random_model(3 + 2 * i, DT, i as u64)
        };
        b = b.channel(cfg, spec);
    }
    b.build().unwrap()
}

#[test]
fn two_runs_with_the_same_inputs_are_bit_identical() {
    let run = || {
        let mut r = mixed_rig(7);
        let mut f = InputFrame::new(6);
        let mut out = Vec::new();
        for k in 0..1000u64 {
            for ch in 0..6 {
                f.set_cmd(ch, 0.3 * ((k as f64) * 0.01 + ch as f64).sin(), k + 1, k);
                f.set_load(ch, (k % 7) as f64, k + 1, k);
            }
            out.extend_from_slice(r.step(&f));
        }
        out
    };
    let (a, b) = (run(), run());
    assert_eq!(a.len(), 6000);
    // Compare bit patterns so that even NaN or -0.0 differences would show.
    let bits = |v: &[ChannelStatus]| -> Vec<[u64; 5]> {
        v.iter()
            .map(|s| {
                [
                    s.cmd_applied.to_bits(),
                    s.load_torque.to_bits(),
                    s.delta.to_bits(),
                    s.delta_dot.to_bits(),
                    s.delta_ddot.to_bits(),
                ]
            })
            .collect()
    };
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(a, b);
}

#[test]
fn an_input_published_before_tick_k_sample_is_applied_at_tick_k() {
    let mut bus = InputBus::new(1);
    let mut w = bus.writer();
    let mut ls = Executive::new(rig(ChannelConfig::default()), SchedConfig::new(1_000_000))
        .inputs(bus.into_sampler())
        .into_lockstep();
    ls.run(10);
    for k in 10..60u64 {
        let v = 0.001 * k as f64;
        let seq = w.stage_cmd(0, v).unwrap();
        w.publish();
        let s = ls.step()[0];
        assert_eq!(ls.rig().tick(), k + 1);
        assert_eq!(s.cmd_applied, v, "tick {k}");
        assert_eq!(s.last_seq, seq);
    }
    // And it already moves the δ published at that tick (y = Cx[k+1] + Du[k]).
    let mut a = ls.rig().clone();
    let mut b = a.clone();
    let mut f = InputFrame::new(1);
    f.set_cmd(0, 1.0, 1000, 1000);
    let moved = a.step(&f)[0].delta;
    f.set_cmd(0, 0.059, 1000, 1000);
    let held = b.step(&f)[0].delta;
    assert!(moved > held, "{moved} vs {held}");
}

#[test]
fn clearing_any_failure_leaves_the_state_alone_and_resumes_without_a_jump() {
    let failures = [
        Failure::Stuck,
        Failure::Hardover(HardoverDir::Min),
        Failure::Float,
        Failure::Drift { rate_rad_s: 0.3 },
        Failure::Oscillatory {
            amplitude_rad: 0.01,
            frequency_hz: 3.0,
        },
        Failure::Delayed { extra_ticks: 2 },
        Failure::Intermittent {
            start_probability: 0.2,
            min_ticks: 1,
            max_ticks: 3,
        },
    ];
    for f in failures {
        let mut r = rig(ChannelConfig {
            stops: Some(Stops {
                min_rad: -0.3,
                max_rad: 0.3,
            }),
            rate_limit: Some(RateLimit {
                up_rad_s: 1.0,
                down_rad_s: 1.0,
            }),
            delay: TransportDelay {
                ticks: 0,
                max_extra_ticks: 2,
            },
            ..Default::default()
        });
        let mut d = Driver::new();
        d.run(&mut r, 0.05, 200);
        r.set_failure(0, f).unwrap();
        let during = d.run(&mut r, 0.05, 100);
        assert!(
            during.iter().all(|s| s.flags.contains(Flags::FAILURE)),
            "{f:?}"
        );
        let x = r.state(0).unwrap().to_vec();
        r.clear_failure(0, f.kind()).unwrap();
        assert_eq!(
            r.state(0).unwrap(),
            &x[..],
            "{f:?}: clearing touched the state"
        );
        assert!(!r.failures(0).unwrap().any());
        let after = d.tick(&mut r, 0.05, 0.0);
        assert!(!after.flags.contains(Flags::FAILURE) && !after.flags.contains(Flags::DROPOUT));
        // δ moves by at most what one tick of the servo can do (|δ̇|·dt plus a margin).
        let last = during[99];
        let bound = (last.delta_dot.abs() + 0.1) * DT;
        assert!(
            (after.delta - last.delta).abs() <= bound,
            "{f:?}: δ jumped {} > {bound}",
            after.delta - last.delta
        );
    }
}

// Issue 11 (robustness): sizes and values read from a file are bounded
// before anything is allocated, and nothing from inside the chain can
// poison the plant.

fn build_err(cfg: ChannelConfig) -> ConfigError {
    match RigBuilder::new(DT)
        .channel(cfg, servo_with_float(DT, 60.0))
        .build()
    {
        Err(RigBuildError::Config { source, .. }) => *source,
        other => panic!("expected a config error, got {other:?}"),
    }
}

#[test]
fn issue11_a_delay_of_u32_max_ticks_is_refused_before_allocating() {
    // Before: `DelayLine::new` allocated 4294967296 × 8 bytes and aborted.
    for delay in [
        TransportDelay {
            ticks: u32::MAX,
            max_extra_ticks: 0,
        },
        TransportDelay {
            ticks: 0,
            max_extra_ticks: u32::MAX,
        },
        TransportDelay {
            ticks: u32::MAX,
            max_extra_ticks: u32::MAX,
        },
        TransportDelay {
            ticks: MAX_DELAY_TICKS,
            max_extra_ticks: 1,
        },
    ] {
        let e = build_err(ChannelConfig {
            delay,
            ..Default::default()
        });
        assert_eq!(e.field, "delay.ticks");
        assert_eq!(e.limit, Some(f64::from(MAX_DELAY_TICKS)));
        assert!(
            e.to_string()
                .starts_with("delay.ticks plus delay.max_extra_ticks must be <= 65536 (got "),
            "{e}"
        );
    }
    // The bound itself is fine.
    rig(ChannelConfig {
        delay: TransportDelay {
            ticks: MAX_DELAY_TICKS - 5,
            max_extra_ticks: 5,
        },
        ..Default::default()
    });
}

fn with_failure(failure: Failure) -> ChannelConfig {
    ChannelConfig {
        failures: vec![ScheduledFailure {
            failure,
            start: Trigger::Tick(1),
            end: None,
        }],
        ..Default::default()
    }
}

#[test]
fn issue11_values_that_would_poison_the_plant_are_refused_at_load_with_their_bound() {
    let q = |quantum| Sensor {
        delta: SensorStage {
            quantum,
            ..Default::default()
        },
        ..Default::default()
    };
    let cases: Vec<(ChannelConfig, &str, f64)> = vec![
        (
            with_failure(Failure::Oscillatory {
                amplitude_rad: 0.01,
                frequency_hz: 1e308,
            }),
            "frequency_hz",
            500.0,
        ),
        (
            // Exactly Nyquist aliases to a constant: refused too.
            with_failure(Failure::Oscillatory {
                amplitude_rad: 0.01,
                frequency_hz: 500.0,
            }),
            "frequency_hz",
            500.0,
        ),
        (
            with_failure(Failure::Oscillatory {
                amplitude_rad: 1e308,
                frequency_hz: 5.0,
            }),
            "amplitude_rad",
            FULL_TURN_RAD,
        ),
        (
            with_failure(Failure::Drift { rate_rad_s: 1e308 }),
            "rate_rad_s",
            FULL_TURN_RAD,
        ),
        (
            ChannelConfig {
                bias_rad: 1e308f64.to_radians(),
                ..Default::default()
            },
            "bias_rad",
            FULL_TURN_RAD,
        ),
        (
            ChannelConfig {
                sensor: Sensor {
                    delta: SensorStage {
                        noise_std: 1e308,
                        ..Default::default()
                    },
                    ..Default::default()
                },
                ..Default::default()
            },
            "sensor.delta.noise_std",
            FULL_TURN_RAD,
        ),
        (
            ChannelConfig {
                sensor: q(5e-324),
                ..Default::default()
            },
            "sensor.delta.quantum",
            MIN_QUANTUM,
        ),
        (
            ChannelConfig {
                sensor: q(1e308),
                ..Default::default()
            },
            "sensor.delta.quantum",
            FULL_TURN_RAD,
        ),
        (
            ChannelConfig {
                stops: Some(Stops {
                    min_rad: -1e308,
                    max_rad: 1e308,
                }),
                ..Default::default()
            },
            "stops.min_rad",
            FULL_TURN_RAD,
        ),
        (
            ChannelConfig {
                initial_cmd_rad: 7.0,
                ..Default::default()
            },
            "initial_cmd_rad",
            FULL_TURN_RAD,
        ),
    ];
    for (cfg, field, limit) in cases {
        let e = build_err(cfg);
        assert_eq!((e.field, e.limit), (field, Some(limit)), "{e}");
        assert!(e.to_string().contains(&display_number(limit)), "{e}");
    }
    // The reach grows with the travel: 10 × the stops' span.
    let travel = ChannelConfig {
        stops: Some(Stops {
            min_rad: -1.0,
            max_rad: 1.0,
        }),
        bias_rad: 19.0,
        ..Default::default()
    };
    assert_eq!(ChannelBounds::of(&travel, DT).reach_rad, 20.0);
    rig(travel);
    // Rates scale the reach by the tick: δ̈ noise of 1e6 rad/s² is fine at 1 kHz.
    rig(ChannelConfig {
        sensor: Sensor {
            delta_ddot: SensorStage {
                noise_std: 1e6,
                quantum: 1e-3,
                ..Default::default()
            },
            ..Default::default()
        },
        ..Default::default()
    });
}

#[test]
fn issue11_a_finite_command_beyond_the_reach_is_rejected_like_nan() {
    // No limits: before, 1e308 went into the plant and δ became inf, then NaN.
    let mut r = rig(ChannelConfig::default());
    let mut d = Driver::new();
    d.run(&mut r, 0.1, 5);
    for bad in [1e308, -1e308, 7.0, f64::MAX] {
        let s = d.tick(&mut r, bad, 0.0);
        assert!(s.flags.contains(Flags::REJECTED), "{bad}: {s:?}");
        assert_eq!(s.cmd_applied, 0.1);
        assert!(s.delta.is_finite());
    }
    let s = d.tick(&mut r, 6.0, 0.0);
    assert!(!s.flags.contains(Flags::REJECTED));
    assert_eq!(s.cmd_applied, 6.0);
    assert_eq!(r.counters(0).unwrap().rejected_cmds, 4);
}

#[test]
fn issue11_run_time_failures_beyond_the_bounds_are_refused_and_counted() {
    let mut r = rig(ChannelConfig::default());
    let mut d = Driver::new();
    for f in [
        Failure::Oscillatory {
            amplitude_rad: 0.01,
            frequency_hz: 1e308,
        },
        Failure::Drift { rate_rad_s: 1e308 },
        Failure::Oscillatory {
            amplitude_rad: 1e308,
            frequency_hz: 1.0,
        },
    ] {
        let e = r
            .apply(FailureCommand {
                channel: 0,
                action: FailureAction::Set(f),
            })
            .unwrap_err();
        assert!(
            matches!(e, FailureError::Parameter { channel: 0, error } if error.limit.is_some()),
            "{e}"
        );
    }
    assert_eq!(r.failure_command_errors().0, 3);
    assert_eq!(r.failures(0).unwrap(), ActiveFailures::default());
    for s in d.run(&mut r, 0.1, 50) {
        assert!(s.delta.is_finite() && !s.flags.contains(Flags::FAILURE));
    }
    // A drift within bounds keeps the command within the reach however long it runs.
    r.set_failure(0, Failure::Drift { rate_rad_s: 6.0 })
        .unwrap();
    let last = d.run(&mut r, 0.1, 3000).pop().unwrap();
    assert_eq!(last.cmd_applied, FULL_TURN_RAD);
}

#[test]
fn issue11_plant_guard_holds_the_last_finite_output_and_recovers() {
    // A finite load torque no hinge sees drives the plant to inf, then NaN.
    let mut r = rig(ChannelConfig::default());
    let mut d = Driver::new();
    let before = d.run(&mut r, 0.1, 200).pop().unwrap();
    let mut faulted = 0;
    for _ in 0..20 {
        let s = d.tick(&mut r, 0.1, 1e308);
        assert!(
            s.delta.is_finite() && s.delta_dot.is_finite() && s.delta_ddot.is_finite(),
            "{s:?}"
        );
        if s.flags.contains(Flags::PLANT_FAULT) {
            faulted += 1;
            assert_eq!(s.delta, before.delta, "held at the last published delta");
            assert_eq!((s.delta_dot, s.delta_ddot), (0.0, 0.0));
        }
    }
    assert!(faulted > 0);
    assert!(r.state(0).unwrap().iter().all(|x| x.is_finite()));
    assert_eq!(r.counters(0).unwrap().plant_fault_ticks, faulted);
    // The load goes away: the plant runs on from where it was held.
    let after = d.run(&mut r, 0.1, 500);
    assert!(after.iter().all(|s| !s.flags.contains(Flags::PLANT_FAULT)));
    assert!((after.last().unwrap().delta - 0.1).abs() < 1e-3);
}

#[test]
fn issue11_a_held_non_finite_load_torque_is_counted_once_per_sample() {
    let mut r = rig(ChannelConfig::default());
    let mut d = Driver::new();
    d.tick(&mut r, 0.0, 3.0);
    let mut frame = InputFrame::new(1);
    frame.set_cmd(0, 0.0, 1, 1);
    frame.set_load(0, f64::NAN, 7, 7);
    // The frame holds the bad sample for ten ticks (sample & hold).
    let flagged = (0..10)
        .filter(|_| r.step(&frame)[0].flags.contains(Flags::REJECTED))
        .count();
    assert_eq!(flagged, 1);
    assert_eq!(r.counters(0).unwrap().rejected_loads, 1);
    assert_eq!(r.status()[0].load_torque, 3.0);
    // A new bad sample counts again.
    frame.set_load(0, f64::INFINITY, 8, 8);
    r.step(&frame);
    assert_eq!(r.counters(0).unwrap().rejected_loads, 2);
}

#[test]
fn issue11_a_rig_of_more_than_max_channels_is_refused() {
    let mut b = RigBuilder::new(DT);
    for _ in 0..=MAX_CHANNELS {
        b = b.channel(ChannelConfig::default(), servo_with_float(DT, 60.0));
    }
    assert_eq!(
        b.build().unwrap_err(),
        RigBuildError::TooManyChannels(MAX_CHANNELS + 1)
    );
}

#[test]
fn issue11_a_matrix_shape_whose_product_wraps_is_refused() {
    let m = RowMajorMatrix {
        rows: 1 << 32,
        cols: 1 << 32,
        data: Vec::new(),
    };
    assert!(m.to_dmatrix().is_none());
}
