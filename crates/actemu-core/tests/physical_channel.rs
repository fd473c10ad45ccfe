//! A channel in the non-linear physical mode behaves as a linear channel
//! does under the effects chain and failures: with every non-linearity off
//! it tracks the linear channel of the same model through float (the state
//! carried to the float plant and back), stuck, hardover and the stops;
//! with friction on it differs; and it is deterministic.

use actemu_core::testing::{physical_servo, servo_with_float};
use actemu_core::*;

const DT: f64 = 1e-3;
const WN: f64 = 50.0;

/// Float, stuck and hardover in turn, with stops to run into.
fn config() -> ChannelConfig {
    let failure = |f, on: u64, off: u64| ScheduledFailure {
        failure: f,
        start: Trigger::Tick(on),
        end: Some(Trigger::Tick(off)),
    };
    ChannelConfig {
        name: "fin".into(),
        stops: Some(Stops {
            min_rad: -0.2,
            max_rad: 0.2,
        }),
        failures: vec![
            failure(Failure::Float, 100, 200),
            failure(Failure::Stuck, 300, 400),
            failure(Failure::Hardover(HardoverDir::Max), 500, 600),
        ],
        ..Default::default()
    }
}

fn friction(tc: f64) -> Nonlinearities {
    let mut nl = Nonlinearities::default();
    nl.set("hinge_coulomb", tc).unwrap();
    nl.set("hinge_coulomb_band", 1e-3).unwrap();
    nl
}

/// δ, δ̇, δ̈ and the flags of channel 0 over 800 ticks of a command step
/// with a load torque.
fn run(spec: impl Into<ChannelPlantSpec>) -> Vec<([f64; 3], Flags)> {
    let mut rig = RigBuilder::new(DT).channel(config(), spec).build().unwrap();
    let mut frame = InputFrame::new(1);
    (0..800u64)
        .map(|k| {
            let s = |value| Sample {
                value,
                seq: k + 1,
                stamp_ns: k,
            };
            frame.offer_cmd(0, s(if k < 700 { 0.1 } else { -0.3 }));
            frame.offer_load(0, s(20.0));
            let st = rig.step(&frame)[0];
            ([st.delta, st.delta_dot, st.delta_ddot], st.flags)
        })
        .collect()
}

#[test]
fn physical_channel_with_nonlinearities_off_tracks_the_linear_channel_through_failures() {
    let lin = run(servo_with_float(DT, WN));
    let phys = run(physical_servo(DT, WN, Nonlinearities::default()));
    for out in 0..3 {
        let peak = lin.iter().map(|(y, _)| y[out].abs()).fold(0.0, f64::max);
        for (k, ((a, fa), (b, fb))) in lin.iter().zip(&phys).enumerate() {
            assert!(
                (a[out] - b[out]).abs() <= 1e-9 * peak,
                "tick {k} output {out}: linear {} physical {}",
                a[out],
                b[out]
            );
            assert_eq!(fa, fb, "tick {k}");
        }
    }
    // The failures acted: stuck held δ, hardover ran into the stop.
    assert_eq!(phys[350].0[1], 0.0);
    assert_eq!(phys[320].0[0], phys[380].0[0]);
    assert!(phys[599].1.contains(Flags::SATURATED));
}

#[test]
fn physical_channel_with_friction_differs_and_repeats_bit_for_bit() {
    let lin = run(servo_with_float(DT, WN));
    let a = run(physical_servo(DT, WN, friction(30.0)));
    let b = run(physical_servo(DT, WN, friction(30.0)));
    let bits = |v: &[([f64; 3], Flags)]| -> Vec<u64> {
        v.iter()
            .flat_map(|(y, _)| y.iter().map(|x| x.to_bits()))
            .collect()
    };
    assert_eq!(bits(&a), bits(&b));
    // The friction holds the load back against TL: δ settles apart.
    assert!(
        (a[99].0[0] - lin[99].0[0]).abs() > 1e-4,
        "{:?} {:?}",
        a[99],
        lin[99]
    );
}

#[test]
fn physical_channel_state_reads_and_sets_like_a_linear_one() {
    let mut rig = RigBuilder::new(DT)
        .channel(config(), physical_servo(DT, WN, Nonlinearities::default()))
        .build()
        .unwrap();
    assert_eq!(rig.state(0).unwrap().len(), 3);
    assert!(rig.set_state(0, &[0.0, 0.05, 0.0]));
    assert!(!rig.set_state(0, &[0.0; 4]));
    let st = rig.step(&InputFrame::new(1))[0];
    assert!((st.delta - 0.05).abs() < 1e-3, "{}", st.delta);
}
