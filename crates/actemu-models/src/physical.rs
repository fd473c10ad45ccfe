//! Where the non-linearities of the physical mode act in each model's
//! equations: named points, each a linear signal of the model's state and
//! inputs and the column of ẋ along which a correction to that term enters.
//! The types know nothing of the stepper (the runtime maps them to
//! `actemu_core::Site`s); the build fills them in from the same equations
//! as the linear model, so the two cannot drift apart.

/// A physical element of a model where a non-linearity acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum PhysicalPoint {
    /// EMA-B: the controller output vi (V) that drives the current
    /// amplifier and the motor (`Kv·vi`, eq. 4.3.5.1); the column is per
    /// volt.
    ControllerOutput,
    /// EMA-A: the amplifier output voltage Vo (V): without the motor and
    /// amplifier dynamics the signal `Ka·Vi`; with them `Ka·Vi` driving
    /// the amplifier lag, so Vo stays within the limit (column per volt).
    AmplifierVoltage,
    /// EMA-A: the motor current `(Vo − Kemf·Θ̇)/Rm` (A); the column is per
    /// ampere (`Kt`).
    MotorCurrent,
    /// The motor rate (μ̇ of EMA-B, Θ̇ of EMA-A, rad/s); the column is per
    /// ft-lb of torque on the motor (eq. 4.3.5.1: `1/Jm`).
    MotorRate,
    /// EMA-B: the screw rate θ̇ (rad/s); the column is per ft-lb of torque
    /// on the screw (eq. 4.3.5.3: `1/Ja`).
    ScrewRate,
    /// EMA-B: the gear deflection `ε = μ/Ngr − θ` (rad); the column is per
    /// radian of ε in the gear spring `Kgs·ε` (eqs. 4.3.5.1, 4.3.5.3).
    GearDeflection,
    /// Hydraulic A: the valve flow Qv (ft³/s, eq. 4.3.2.9); the column is
    /// per ft³/s.
    ValveFlow,
    /// Hydraulic A: the load pressure PL (lb/ft²), bounded; the column is
    /// how the states move with PL (the DPF state follows it).
    LoadPressure,
    /// Hydraulic B: the ram rate ẋr (ft/s), its valve flow over the piston
    /// area; the column is per ft/s.
    RamRate,
    /// Hydraulic B: the ram force `FL = Kt·(xr − R·δ)` (lb), bounded; the
    /// column is how the states move with xr (the DPF state follows ḞL).
    RamForce,
    /// Simple model: the piston rate ẋp (ft/s); the column is per ft/s.
    PistonRate,
}

/// One [`PhysicalPoint`] of a model: the signal `s = state·x + input·u
/// (+ weight·w of an earlier point)` and the column of ẋ along which a
/// correction `w` to that term enters. Vectors have one entry per state of
/// the assembled model (compensator states included).
#[derive(Debug, Clone, PartialEq)]
pub struct PhysicalSite {
    /// What it is.
    pub point: PhysicalPoint,
    /// The signal's weights on the states.
    pub signal_state: Vec<f64>,
    /// The signal's weights on the inputs `[δc, TL]`.
    pub signal_input: [f64; 2],
    /// An earlier point whose correction is part of the signal (a current
    /// behind a voltage limit), with its weight.
    pub signal_after: Option<(PhysicalPoint, f64)>,
    /// The column of ẋ per unit of correction.
    pub column: Vec<f64>,
    /// The signal is a state quantity to bound (moved along the column)
    /// rather than a term to correct.
    pub bound: bool,
    /// The rate state, for a rate point (friction acts on it).
    pub rate_state: Option<usize>,
}
