//! The real-time executive: overrun policies (forced with an artificially
//! slow tick), set-up warnings, the latency contract on the real-time thread,
//! and lockstep/real-time equivalence. No wall-clock upper bound is asserted.

use actemu_core::testing::{random_model, servo_with_float};
use actemu_core::*;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

const DT: f64 = 1e-3;
const PERIOD: u64 = 1_000_000;

fn rig(n: usize) -> Rig {
    let mut b = RigBuilder::new(DT).seed(5);
    for i in 0..n {
        let cfg = ChannelConfig {
            rate_limit: Some(RateLimit {
                up_rad_s: 2.0,
                down_rad_s: 2.0,
            }),
            stops: Some(Stops {
                min_rad: -0.3,
                max_rad: 0.3,
            }),
            sensor: Sensor {
                delta: SensorStage {
                    bias: 0.0,
                    noise_std: 1e-4,
                    quantum: 0.0,
                },
                ..Default::default()
            },
            failures: vec![ScheduledFailure {
                failure: Failure::Intermittent {
                    start_probability: 0.02,
                    min_ticks: 1,
                    max_ticks: 3,
                },
                start: Trigger::Tick(10),
                end: None,
            }],
            ..Default::default()
        };
        let spec = if i % 2 == 0 {
            servo_with_float(DT, 50.0)
        } else {
            random_model(6, DT, i as u64)
        };
        b = b.channel(cfg, spec);
    }
    b.build().unwrap()
}

/// Sleeps `sleep` in its publish at the given ticks: an artificially slow tick.
struct Slow {
    at: fn(u64) -> bool,
    sleep: Duration,
}

impl TickHook for Slow {
    fn publish(&mut self, frame: &TickFrame<'_>) {
        if (self.at)(frame.tick) {
            std::thread::sleep(self.sleep);
        }
    }
}

fn run_with(policy: OverrunPolicy, at: fn(u64) -> bool, sleep_ms: u64, ticks: u64) -> RunReport {
    let sched = SchedConfig {
        overrun: policy,
        ..SchedConfig::new(PERIOD)
    };
    let stop = AtomicBool::new(false);
    Executive::new(rig(2), sched)
        .hook(move || {
            Box::new(Slow {
                at,
                sleep: Duration::from_millis(sleep_ms),
            })
        })
        .max_ticks(ticks)
        .run(&stop)
        .unwrap()
}

#[test]
fn skip_policy_advances_whole_periods_after_an_overrun() {
    let r = run_with(OverrunPolicy::Skip, |k| k == 5, 4, 20);
    assert_eq!(r.outcome, RunOutcome::TickLimit);
    assert_eq!(r.ticks, 20);
    assert!(r.overruns >= 1);
    // A 4 ms tick at a 1 ms period misses at least 3 whole periods.
    assert!(r.skipped_periods >= 3, "skipped {}", r.skipped_periods);
    assert_eq!(r.rig.tick(), 20, "the tick index counts executed steps");
}

#[test]
fn catch_up_policy_runs_the_late_ticks_back_to_back() {
    let r = run_with(OverrunPolicy::CatchUp, |k| k == 5, 4, 20);
    assert_eq!(r.skipped_periods, 0);
    assert!(r.overruns >= 1);
    // The tick after the slow one woke at least ~3 periods late.
    assert!(
        r.wake_latency.max >= 2_500_000,
        "max wake latency {}",
        r.wake_latency.max
    );
    assert_eq!(r.ticks, 20);
}

#[test]
fn halt_after_n_stops_at_the_nth_overrun() {
    let r = run_with(OverrunPolicy::HaltAfter(3), |_| true, 2, 1000);
    assert_eq!(r.outcome, RunOutcome::HaltedOnOverruns);
    assert_eq!(r.overruns, 3);
    assert_eq!(r.ticks, 3);
}

#[test]
fn stop_flag_ends_the_run() {
    let stop = Arc::new(AtomicBool::new(false));
    let h = Executive::new(rig(1), SchedConfig::new(PERIOD))
        .spawn(stop.clone())
        .unwrap();
    std::thread::sleep(Duration::from_millis(30));
    stop.store(true, Ordering::Relaxed);
    let r = h.join().unwrap().unwrap();
    assert_eq!(r.outcome, RunOutcome::Stopped);
    assert!(r.ticks > 0);
}

#[test]
fn refused_settings_are_reported_once_and_the_run_goes_on() {
    let sched = SchedConfig {
        cpu: Some(100_000),
        ..SchedConfig::new(PERIOD)
    };
    let r = Executive::new(rig(1), sched)
        .max_ticks(5)
        .run(&AtomicBool::new(false))
        .unwrap();
    assert_eq!(r.ticks, 5);
    assert_eq!(r.warnings.len(), 1);
    assert!(matches!(
        r.warnings[0],
        SetupWarning::Affinity { cpu: 100_000, .. }
    ));
    assert!(r.warnings[0].to_string().contains("cpu 100000"));
    // Priority and mlockall: applied or reported, never fatal.
    let sched = SchedConfig {
        priority: Some(10),
        mlockall: true,
        cpu: Some(0),
        ..SchedConfig::new(PERIOD)
    };
    let r = Executive::new(rig(1), sched)
        .max_ticks(5)
        .run(&AtomicBool::new(false))
        .unwrap();
    assert_eq!(r.ticks, 5);
    assert!(r.warnings.len() <= 3);
}

#[test]
fn bad_schedules_are_refused() {
    let stop = AtomicBool::new(false);
    let e = Executive::new(rig(1), SchedConfig::new(2_000_000))
        .run(&stop)
        .unwrap_err();
    assert_eq!(
        e,
        SchedError::PeriodMismatch {
            period_ns: 2_000_000,
            rig_dt_ns: 1_000_000
        }
    );
    let bad = SchedConfig {
        priority: Some(0),
        ..SchedConfig::new(PERIOD)
    };
    assert_eq!(bad.validate(), Err(SchedError::Priority(0)));
    let bad = SchedConfig {
        overrun: OverrunPolicy::HaltAfter(0),
        ..SchedConfig::new(PERIOD)
    };
    assert_eq!(bad.validate(), Err(SchedError::HaltAfter));
}

/// Publishes, from the real-time thread's publish of tick k, a command for
/// tick k + 1: it is then certainly published before tick k+1's sample.
struct Echo {
    w: InputWriter,
}

impl TickHook for Echo {
    fn publish(&mut self, frame: &TickFrame<'_>) {
        let next = frame.tick + 1;
        self.w
            .stage_cmd_with(0, 1e-3 * next as f64, next, next)
            .unwrap();
        self.w.publish();
    }
}

fn collect(rx: &mut OutputReceiver) -> Vec<(u64, ChannelInput, ChannelStatus)> {
    let mut v = Vec::new();
    while let Some(r) = rx.pop() {
        if let OutputRecord::Channel {
            tick,
            input,
            status,
            ..
        } = r
        {
            v.push((tick, input, status));
        }
    }
    v
}

#[test]
fn real_time_input_published_before_tick_k_is_applied_at_tick_k() {
    let mut bus = InputBus::new(1);
    let w = bus.writer();
    let (sink, mut rx) = output_ring(300, 1, 1);
    let r = Executive::new(rig(1), SchedConfig::new(PERIOD))
        .inputs(bus.into_sampler())
        .output(sink)
        .hook(move || Box::new(Echo { w }))
        .max_ticks(200)
        .run(&AtomicBool::new(false))
        .unwrap();
    assert_eq!(r.dropped_ticks, [0]);
    let recs = collect(&mut rx);
    assert_eq!(recs.len(), 200);
    for (tick, input, status) in &recs[1..] {
        assert_eq!(input.cmd.seq, *tick, "sampled at tick {tick}");
        assert_eq!(status.last_seq, *tick);
    }
}

#[test]
fn lockstep_replay_of_a_real_time_run_is_bit_identical() {
    const N: usize = 8;
    let mut bus = InputBus::new(N);
    let mut w = bus.writer();
    let (sink, mut rx) = output_ring(600, N, 1);
    let stop = Arc::new(AtomicBool::new(false));
    let wstop = Arc::new(AtomicBool::new(false));
    let ws = wstop.clone();
    // A transport thread writing asynchronously: which value each tick
    // samples is up to timing; the replay uses what was sampled.
    let writer = std::thread::spawn(move || {
        let mut k = 0u64;
        while !ws.load(Ordering::Relaxed) {
            for ch in 0..N {
                w.stage_cmd(ch, 0.25 * ((k as f64) * 0.003 + ch as f64).sin())
                    .unwrap();
                w.stage_load(ch, ((k + ch as u64) % 11) as f64 * 0.1)
                    .unwrap();
            }
            w.publish();
            k += 1;
            std::thread::sleep(Duration::from_micros(370));
        }
    });
    let r = Executive::new(rig(N), SchedConfig::new(PERIOD))
        .inputs(bus.into_sampler())
        .output(sink)
        .max_ticks(500)
        .spawn(stop)
        .unwrap()
        .join()
        .unwrap()
        .unwrap();
    wstop.store(true, Ordering::Relaxed);
    writer.join().unwrap();
    assert_eq!(r.dropped_ticks, [0]);
    let recs = collect(&mut rx);
    assert_eq!(recs.len(), 500 * N);

    let mut ls = Executive::new(rig(N), SchedConfig::new(PERIOD)).into_lockstep();
    let mut inputs = vec![ChannelInput::default(); N];
    for tick in 0..500usize {
        let chunk = &recs[tick * N..(tick + 1) * N];
        for (ch, (t, input, _)) in chunk.iter().enumerate() {
            assert_eq!(*t, tick as u64);
            inputs[ch] = *input;
        }
        let got = ls.step_with(&inputs);
        for (ch, (_, _, want)) in chunk.iter().enumerate() {
            assert_eq!(
                got[ch].delta.to_bits(),
                want.delta.to_bits(),
                "tick {tick} ch {ch}"
            );
            assert_eq!(got[ch], *want, "tick {tick} ch {ch}");
        }
    }
    assert_eq!(ls.rig().state(0), r.rig.state(0));
}
