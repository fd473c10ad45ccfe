//! The real-time path allocates nothing after start-up: a counting global
//! allocator sees 0 allocations over many ticks of a 64-channel mixed rig,
//! through the whole tick (the command queue with its acknowledgements and
//! failure log: failure commands and limits changes; input sampling from two writers,
//! hooks, effects chain with every stage and failure, plant stepping, ring
//! pushes, timing statistics), in lockstep and in real time; and the
//! physical mode's step with a site of every law.
//!
//! `harness = false`: the test harness's own threads and output would
//! otherwise allocate while the counter is armed.

use actemu_core::testing::{physical_servo, random_model, servo_with_float};
use actemu_core::*;
use actemu_testkit::CountingAlloc;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

// Counts only the thread under test (writer threads may allocate).
#[global_allocator]
static A: CountingAlloc = CountingAlloc::new();

const DT: f64 = 1e-3;
const N: usize = 64;

fn full_config(i: usize) -> ChannelConfig {
    ChannelConfig {
        name: format!("ch{i}"),
        initial_cmd_rad: 0.0,
        deadband: Some(Deadband { width_rad: 1e-4 }),
        hysteresis: Some(Hysteresis { width_rad: 1e-4 }),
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
            max_extra_ticks: 4,
        },
        stops: Some(Stops {
            min_rad: -0.25,
            max_rad: 0.25,
        }),
        sensor: Sensor {
            delta: SensorStage {
                bias: 1e-4,
                noise_std: 1e-4,
                quantum: 1e-5,
            },
            delta_dot: SensorStage {
                bias: 0.0,
                noise_std: 1e-3,
                quantum: 0.0,
            },
            delta_ddot: SensorStage::default(),
        },
        timeout: Some(CommandTimeout {
            after_s: 0.05,
            action: match i % 3 {
                0 => TimeoutAction::Hold,
                1 => TimeoutAction::Neutral { position_rad: 0.0 },
                _ => TimeoutAction::Float,
            },
        }),
        failures: vec![ScheduledFailure {
            failure: [
                Failure::Stuck,
                Failure::Hardover(HardoverDir::Max),
                Failure::Float,
                Failure::Drift { rate_rad_s: 0.1 },
                Failure::Oscillatory {
                    amplitude_rad: 0.01,
                    frequency_hz: 5.0,
                },
                Failure::Delayed { extra_ticks: 3 },
                Failure::Intermittent {
                    start_probability: 0.05,
                    min_ticks: 1,
                    max_ticks: 4,
                },
            ][i % 7],
            start: Trigger::Tick(50 + i as u64),
            end: Some(Trigger::Tick(250 + i as u64)),
        }],
    }
}

fn build_rig() -> Rig {
    let mut b = RigBuilder::new(DT).seed(11);
    for i in 0..N {
        // Mixed sizes: the 3-state servo, fixed kernels 4..=12 and flat 14,
        // and every eighth channel the servo in the physical mode with hinge
        // friction (sub-steps, the float plant's state hand-over).
        let mut friction = Nonlinearities::default();
        friction.set("hinge_coulomb", 5.0).unwrap();
        friction.set("hinge_coulomb_band", 1e-2).unwrap();
        let spec: ChannelPlantSpec = match i % 8 {
            0 => servo_with_float(DT, 50.0).into(),
            4 => physical_servo(DT, 50.0, friction).into(),
            1 | 5 => random_model(4 + i % 9, DT, i as u64).into(),
            2 | 6 => random_model(12, DT, i as u64).into(),
            _ => random_model(14, DT, i as u64).into(),
        };
        b = b.channel(full_config(i), spec);
    }
    b.build().unwrap()
}

struct Hook {
    published: u64,
    arm_at: Option<(u64, u64)>,
}

impl TickHook for Hook {
    fn sample(&mut self, tick: u64, inputs: &mut InputFrame) {
        inputs.offer_cmd(
            3,
            Sample {
                value: 0.01 * (tick % 10) as f64,
                seq: tick + 1,
                stamp_ns: u64::MAX / 2 + tick,
            },
        );
    }
    fn publish(&mut self, frame: &TickFrame<'_>) {
        self.published += frame.status.len() as u64;
        if let Some((on, off)) = self.arm_at {
            if frame.tick == on {
                A.arm();
            }
            if frame.tick == off {
                A.disarm();
            }
        }
    }
}

fn writer_thread(mut w: InputWriter, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<u64> {
    std::thread::spawn(move || {
        let mut k = 0u64;
        while !stop.load(Ordering::Relaxed) {
            for ch in 0..N {
                // Every 9th channel goes silent sometimes so timeouts fire.
                if ch % 9 == 0 && (k / 100) % 2 == 1 {
                    continue;
                }
                let v = if k.is_multiple_of(97) {
                    f64::NAN
                } else {
                    0.4 * ((k as f64) * 0.01 + ch as f64).sin()
                };
                w.stage_cmd(ch, v).unwrap();
                w.stage_load(ch, (ch % 5) as f64).unwrap();
            }
            w.publish();
            k += 1;
            std::thread::sleep(std::time::Duration::from_micros(300));
        }
        k
    })
}

fn lockstep_allocates_nothing() {
    let mut bus = InputBus::new(N);
    let fsw = bus.writer();
    let mut sim = bus.writer();
    let (mut tx, rx, mut acks) = failure_queue_acked(16);
    let (log_sink, mut log) = failure_log(16);
    let (sink, mut rec) = output_ring(64, N, 1);
    let (sink2, _rec2) = output_ring(4, N, 10); // fills up: full-ring path too
    let mut ls = Executive::new(build_rig(), SchedConfig::new(1_000_000))
        .inputs(bus.into_sampler())
        .failures(rx)
        .failure_log(log_sink)
        .output(sink)
        .output(sink2)
        .hook(|| {
            Box::new(Hook {
                published: 0,
                arm_at: None,
            })
        })
        .into_lockstep();
    let stop = Arc::new(AtomicBool::new(false));
    let t = writer_thread(fsw, stop.clone());
    ls.run(20); // warm-up
    let mut drained = 0u64;
    let mut logged = 0u64;
    // Room for the three acknowledgements before the counter is armed.
    let mut applied = Vec::with_capacity(8);
    A.arm();
    for k in 0..2000u64 {
        if k == 100 {
            let _ = tx.send(FailureCommand {
                channel: 5,
                action: FailureAction::Set(Failure::Stuck),
            });
        }
        if k == 200 {
            let _ = tx.send_limits(LimitsCommand {
                channel: 5,
                rate_limit: Some(RateLimit {
                    up_rad_s: 0.5,
                    down_rad_s: 0.5,
                }),
                position_limits: Some(PositionLimits {
                    min_rad: -0.1,
                    max_rad: 0.1,
                }),
            });
        }
        if k == 300 {
            let _ = tx.send(FailureCommand {
                channel: 5,
                action: FailureAction::ClearAll,
            });
        }
        sim.stage_load_with(7, 1.0, k + 1, k).unwrap();
        sim.publish();
        ls.step();
        while rec.pop().is_some() {
            drained += 1;
        }
        while let Some(a) = acks.pop() {
            applied.push(a);
        }
        while log.pop().is_some() {
            logged += 1;
        }
    }
    A.disarm();
    stop.store(true, Ordering::Relaxed);
    let writes = t.join().unwrap();
    let n = A.take();
    let c = ls.rig().counters(0).unwrap();
    println!(
        "lockstep: 2000 ticks x {N} channels, {n} allocations; writer published {writes} times, {drained} records drained, tet p99 {} ns, stale ticks ch0 {}",
        ls.stats().tet.summary().p99,
        c.stale_ticks
    );
    assert!(drained > 0 && writes > 0);
    assert_eq!(n, 0, "allocations on the tick path");
    assert_eq!(logged, 3, "every queued command logged");
    assert!(
        matches!(
            applied[1],
            Applied::Limits(AppliedLimits {
                tick: 220,
                result: Ok(()),
                ..
            })
        ),
        "the limits change acknowledged at its tick: {applied:?}"
    );
    assert_eq!(
        ls.rig().config(5).unwrap().rate_limit.unwrap().up_rad_s,
        0.5
    );
}

fn realtime_allocates_nothing() {
    let mut bus = InputBus::new(N);
    let fsw = bus.writer();
    let (sink, mut rec) = output_ring(1000, N, 1);
    let stop = Arc::new(AtomicBool::new(false));
    let ex = Executive::new(build_rig(), SchedConfig::new(1_000_000))
        .inputs(bus.into_sampler())
        .output(sink)
        .hook(|| {
            Box::new(Hook {
                published: 0,
                arm_at: Some((20, 399)),
            })
        })
        .max_ticks(400);
    let wstop = Arc::new(AtomicBool::new(false));
    let t = writer_thread(fsw, wstop.clone());
    let report = ex.spawn(stop).unwrap().join().unwrap().unwrap();
    wstop.store(true, Ordering::Relaxed);
    t.join().unwrap();
    let n = A.take();
    let mut records = 0;
    while rec.pop().is_some() {
        records += 1;
    }
    println!(
        "real time: {} ticks x {N} channels at 1 kHz, {n} allocations in ticks 20..399; wake p99 {} ns, tet p99 {} ns, overruns {}, {records} records",
        report.ticks, report.wake_latency.p99, report.tet.p99, report.overruns
    );
    assert_eq!(report.ticks, 400);
    assert_eq!(n, 0, "allocations on the real-time thread");
}

/// A scenario in the tick: timed failures, overrides and releases on every
/// channel, a condition per channel, the failure log and the event ring.
fn scenario_allocates_nothing() {
    use actemu_core::scenario::{Condition, Effect, Scenario, ScenarioAction, When};
    let mut actions = Vec::new();
    for ch in 0..N as u32 {
        let k = 30 + 7 * ch as u64;
        actions.push(ScenarioAction {
            when: When::Tick(k),
            effects: vec![Effect::Override {
                channel: ch,
                cmd_rad: Some(0.2),
                load: Some(1.0),
            }],
        });
        actions.push(ScenarioAction {
            when: When::Tick(k + 500),
            effects: vec![Effect::Release { channel: ch }],
        });
        actions.push(ScenarioAction {
            when: When::Tick(k + 100),
            effects: vec![Effect::Failure(FailureCommand {
                channel: ch,
                action: FailureAction::Set(Failure::Drift { rate_rad_s: 0.01 }),
            })],
        });
        actions.push(ScenarioAction {
            when: When::Met(Condition::AbsDeltaAbove {
                channel: ch,
                rad: 0.05,
            }),
            effects: vec![Effect::Failure(FailureCommand {
                channel: ch,
                action: FailureAction::ClearAll,
            })],
        });
    }
    let n_actions = actions.len();
    let mut sc = Scenario::new(actions, N).unwrap();
    let mut events = sc.events();
    let (fs, mut fl) = failure_log(4 * N);
    let mut ls = Executive::new(build_rig(), SchedConfig::new(1_000_000))
        .scenario(sc)
        .failure_log(fs)
        .into_lockstep();
    ls.run(20); // warm-up
    A.arm();
    let mut fired = 0;
    let mut logged = 0;
    for _ in 0..2000u64 {
        ls.step();
        while events.pop().is_some() {
            fired += 1;
        }
        while fl.pop().is_some() {
            logged += 1;
        }
    }
    A.disarm();
    let n = A.take();
    println!(
        "scenario: 2000 ticks x {N} channels, {n_actions} actions, {fired} fired, {logged} failure commands logged, {n} allocations"
    );
    assert!(fired >= 3 * N, "the timed actions fired ({fired})");
    assert_eq!(n, 0, "allocations on the tick path with a scenario");
}

/// The physical mode's step with a site of every law (Coulomb and
/// stiction at the hinge, a saturation, a dead zone and a bound) on the
/// shipped Stage-1 EMA model.
fn physical_mode_step_allocates_nothing() {
    let f = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../launch-configs/models/actor_models.inp");
    let inp = actemu_models::read_inp(&f).unwrap();
    let m = inp
        .data_sets
        .iter()
        .find(|s| s.title == "Electro-Mechanical Stage-1 Actuator")
        .unwrap()
        .build()
        .unwrap();
    let n = m.ss.n_states();
    let nl = Nonlinearities {
        hinge_coulomb: 5.0,
        hinge_coulomb_band: 1e-2,
        gimbal_static_friction_ft_lb: 200.0,
        ..Default::default()
    };
    let mut sites = hinge_sites(&m.ss, m.delta_dot_state, &nl).unwrap();
    let column: Vec<f64> = (0..n).map(|i| m.ss.b()[(i, 1)]).collect();
    let mut on_delta = vec![0.0; n];
    on_delta[m.delta_state] = 1.0;
    let site = |name, law, signal_state: Vec<f64>, signal_input, column: Vec<f64>| Site {
        name,
        law,
        signal_state,
        signal_input,
        signal_sites: vec![],
        column,
    };
    sites.insert(
        0,
        site(
            "saturation",
            Law::Saturation { limit: 50.0 },
            vec![0.0; n],
            [0.0, 1.0],
            column.clone(),
        ),
    );
    sites.insert(
        1,
        site(
            "dead zone",
            Law::DeadZone { half_width: 1e-4 },
            on_delta.clone(),
            [0.0; 2],
            column,
        ),
    );
    sites.push(site(
        "bound",
        Law::Bound { limit: 0.03 },
        on_delta.clone(),
        [0.0; 2],
        on_delta,
    ));
    let mut p =
        NonlinearPlant::with_sites(&m.ss, DT, m.delta_state, m.delta_dot_state, nl, sites).unwrap();
    A.arm();
    let mut acc = 0.0;
    for k in 0..2000 {
        let u = [if k < 1000 { 0.035 } else { 0.0 }, 20.0];
        acc += std::hint::black_box(p.step(u))[0];
    }
    A.disarm();
    let count = A.take();
    println!(
        "physical mode: 2000 steps x {} sub-steps, {} sites, {count} allocations (Σδ {acc:.3})",
        p.substeps(),
        p.site_names().len()
    );
    assert_eq!(count, 0, "allocations in NonlinearPlant::step");
}

fn main() {
    // The counter itself works: one armed allocation is seen.
    A.arm();
    let v = std::hint::black_box(vec![1u8; 16]);
    A.disarm();
    drop(v);
    assert_eq!(A.take(), 1, "counting allocator self-check");
    lockstep_allocates_nothing();
    realtime_allocates_nothing();
    scenario_allocates_nothing();
    physical_mode_step_allocates_nothing();
    println!("4 passed, 0 failed");
}
