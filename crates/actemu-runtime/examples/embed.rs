//! actemu inside a vehicle simulation: load a shipped rig, step it in
//! lockstep with the simulation's commands and hinge loads, read δ, δ̇, δ̈.
//!
//! `cargo run -p actemu-runtime --example embed [RIG.toml]`

use actemu_runtime::{InputFrame, rig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "launch-configs/shuttle-elevons.toml".into());
    // Every mistake in the file is reported as file:line:col: key: message.
    let rig = rig::load(path.as_ref())?;
    let mut actuators = rig.lockstep();
    let mut inputs = InputFrame::new(rig.actuators.len());
    for k in 0..500u64 {
        let t = k as f64 * rig.dt_s;
        // The simulation's side: a 2° step on channel 0 at t = 0.1 s, under
        // a hinge load torque in the model's unit (ft-lb for the seed's data).
        let cmd = if t >= 0.1 { 2f64.to_radians() } else { 0.0 };
        inputs.set_cmd(0, cmd, k + 1, 0);
        inputs.set_load(0, 500.0, k + 1, 0);
        let out = actuators.step_with(inputs.channels());
        if k % 50 == 49 {
            let s = &out[0];
            println!(
                "t {t:.3} s  {}: delta {:+.5} rad  rate {:+.4} rad/s  accel {:+.2} rad/s^2",
                rig.actuators[0].name, s.delta, s.delta_dot, s.delta_ddot
            );
        }
    }
    Ok(())
}
