//! The parameter sets of the five Flixan actuator types, one struct per type.
//!
//! Field names are the Flixan symbols in lower case (`kav`, `kact`, `kt` …),
//! so a data set transcribed from a Flixan `.Inp` file reads the same in Rust
//! and in a rig's TOML. Units are those of the data set (the seed's data sets
//! use feet, pounds and seconds); the builders never convert units.

use std::fmt;

/// The five actuator types of the Flixan actuator program (manual §4.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ActuatorKind {
    /// Simple generic servo (§4.3.1): first-order velocity servo driving the load
    /// through the series stiffness of actuator, load and backup structure.
    SimpleGeneric,
    /// Electro-hydraulic model A (§4.3.2): flow-control servo valve, oil
    /// compressibility and leakage, dynamic pressure feedback.
    HydraulicA,
    /// Electro-hydraulic model B (§4.3.3): the Space Shuttle linear model with
    /// differential-pressure feedback.
    HydraulicB,
    /// Electro-mechanical model A (§4.3.4): motor, gear reduction, stiff mount.
    ElectromechanicalA,
    /// Electro-mechanical model B (§4.3.5): motor, gear and screw stiffnesses,
    /// PI controller with motor-rate feedback.
    ElectromechanicalB,
}

impl ActuatorKind {
    /// All kinds, in the order of the manual.
    pub const ALL: [ActuatorKind; 5] = [
        ActuatorKind::SimpleGeneric,
        ActuatorKind::HydraulicA,
        ActuatorKind::HydraulicB,
        ActuatorKind::ElectromechanicalA,
        ActuatorKind::ElectromechanicalB,
    ];

    /// The type name as it appears on a Flixan `ACTUATOR INPUT DATA` id line.
    pub fn inp_name(self) -> &'static str {
        match self {
            ActuatorKind::SimpleGeneric => "SIMPLE GENERIC MODEL",
            ActuatorKind::HydraulicA => "HYDRAULIC TYPE A",
            ActuatorKind::HydraulicB => "HYDRAULIC TYPE B",
            ActuatorKind::ElectromechanicalA => "ELECTROMECHANICAL TYPE A",
            ActuatorKind::ElectromechanicalB => "ELECTROMECHANICAL TYPE B",
        }
    }

    /// A short lower-case identifier (`simple`, `hydraulic-a`, …) used in
    /// configs and on the command line.
    pub fn id(self) -> &'static str {
        match self {
            ActuatorKind::SimpleGeneric => "simple",
            ActuatorKind::HydraulicA => "hydraulic-a",
            ActuatorKind::HydraulicB => "hydraulic-b",
            ActuatorKind::ElectromechanicalA => "ema-a",
            ActuatorKind::ElectromechanicalB => "ema-b",
        }
    }

    /// Looks a kind up by its [`id`](Self::id).
    pub fn from_id(id: &str) -> Option<ActuatorKind> {
        ActuatorKind::ALL.into_iter().find(|k| k.id() == id)
    }

    /// The parameter rows of this kind, in the order they are written.
    pub fn specs(self) -> &'static [ParamSpec] {
        match self {
            ActuatorKind::SimpleGeneric => SimpleParams::SPECS,
            ActuatorKind::HydraulicA => HydraulicAParams::SPECS,
            ActuatorKind::HydraulicB => HydraulicBParams::SPECS,
            ActuatorKind::ElectromechanicalA => EmaAParams::SPECS,
            ActuatorKind::ElectromechanicalB => EmaBParams::SPECS,
        }
    }
}

impl fmt::Display for ActuatorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.inp_name())
    }
}

/// What a physically meaningful value of a parameter is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rule {
    /// Strictly positive (inertias, stiffnesses, arms, time constants, loop gains).
    Positive,
    /// Zero or positive (dampings, frictions, bearing springs, optional gains).
    NonNegative,
    /// A 0/1 switch.
    Flag,
}

impl Rule {
    /// True if `v` satisfies the rule.
    pub fn admits(self, v: f64) -> bool {
        match self {
            Rule::Positive => v.is_finite() && v > 0.0,
            Rule::NonNegative => v.is_finite() && v >= 0.0,
            Rule::Flag => v == 0.0 || v == 1.0,
        }
    }

    /// What the rule asks for, for error messages.
    pub fn expectation(self) -> &'static str {
        match self {
            Rule::Positive => "must be > 0",
            Rule::NonNegative => "must be >= 0",
            Rule::Flag => "must be 0 or 1",
        }
    }
}

/// One parameter row of a Flixan data set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParamSpec {
    /// The Flixan symbol (matched case-insensitively when reading).
    pub symbol: &'static str,
    /// The field name in Rust and TOML (the symbol in lower case).
    pub field: &'static str,
    /// The description column.
    pub description: &'static str,
    /// The units column.
    pub units: &'static str,
    /// Which values are physical.
    pub rule: Rule,
}

macro_rules! param_set {
    (
        $(#[$meta:meta])*
        $name:ident {
            $( $field:ident : $sym:literal, $desc:literal, $units:literal, $rule:ident; )+
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub struct $name {
            $(
                #[doc = concat!("`", $sym, "`: ", $desc, " (", $units, ").")]
                pub $field: f64,
            )+
        }

        impl $name {
            /// The parameter rows, in the order they are written.
            pub const SPECS: &'static [ParamSpec] = &[
                $( ParamSpec {
                    symbol: $sym,
                    field: stringify!($field),
                    description: $desc,
                    units: $units,
                    rule: Rule::$rule,
                }, )+
            ];

            /// Builds the set from values in [`Self::SPECS`] order.
            ///
            /// # Panics
            /// If `values` is shorter than [`Self::SPECS`]; callers pass
            /// exactly one value per spec.
            pub fn from_values(values: &[f64]) -> Self {
                let mut it = values.iter().copied();
                $name { $( $field: it.next().expect(concat!("value for ", $sym)), )+ }
            }

            /// The values in [`Self::SPECS`] order.
            pub fn values(&self) -> Vec<f64> {
                vec![ $( self.$field, )+ ]
            }
        }
    };
}

param_set! {
    /// Simple generic actuator (Flixan §4.3.1, figure 4.3.1a).
    SimpleParams {
        kc: "Kc", "Input Command Gain", "volt/rad", Positive;
        ka: "Ka", "Gain of Amplifier", "amps/volt", Positive;
        ksv: "Ksv", "Closed-Loop Actuator Servo Gain", "ft/sec/amp", Positive;
        kact: "Kact", "Actuator Stiffness (Piston+Oil+Electric)", "lb/ft", Positive;
        klod: "Klod", "Load Stiffness, (Con. Surface or Nozzle)", "lb/ft", Positive;
        kbck: "Kbck", "Vehicle Backup Structure Stiffness", "lb/ft", Positive;
        r: "R", "Moment Arm of Actuator Rod from Gimbal", "feet", Positive;
        jl: "Jl", "Load Inertia about the Gimbal", "ft-lb-s^2", Positive;
        kg: "Kg", "Load Gimbal Bearing Spring Constant", "ft-lb/rad", NonNegative;
        bg: "Bg", "Load Gimbal Bearing Viscous Damping", "ft-lb-sec", NonNegative;
        kfb: "Kfb", "Actuator Position Feedback Gain", "volts/ft", Positive;
    }
}

param_set! {
    /// Electro-hydraulic actuator, model A (Flixan §4.3.2).
    HydraulicAParams {
        kc: "Kc", "Input Command Gain", "volt/rad", Positive;
        ka: "Ka", "Gain of Servo-Amplifier", "ma/volt", Positive;
        kv: "Kv", "Power Valve Flow Gain", "ft^3/sec/ma", Positive;
        kdpf: "Kdpf", "Differential Pressure Feedbk Gain", "ma/lb/ft^2", NonNegative;
        tc: "Tc", "Differential Pressure Feedback Time Constant", "sec", Positive;
        cl: "Cl", "Leakage Coeffic. (Orifice+Spool)", "ft^3/sec/lb/ft^2", NonNegative;
        vt: "Vt", "Volume of Compressed Fluid", "ft^3", Positive;
        bm: "BM", "Bulk Modulus of Hydraulic Fluid", "lb/ft^2", Positive;
        km: "Km", "Stiffness of Piston Rod plus Mount Backup", "lb/ft", Positive;
        r: "R", "Moment Arm of Actuator Rod from Gimbal", "feet", Positive;
        a: "A", "Piston Cross-Sectional Area", "feet^2", Positive;
        ie: "Ie", "Engine Inertia about Gimbal", "ft-lb-s^2", Positive;
        fv: "Fv", "Engine Viscous Damping", "ft-lb-sec", NonNegative;
        ksp: "Ksp", "Engine Gimbal Bearing Spring Constant", "ft-lb/rad", NonNegative;
        kf: "Kf", "Position Transducer Feedback Gain", "volts/ft", Positive;
    }
}

param_set! {
    /// Electro-hydraulic actuator, model B (Flixan §4.3.3, the Space Shuttle model).
    HydraulicBParams {
        kav: "Kav", "Total Gain of Amplifier + Torque Motor", "ft-lb/rad", Positive;
        kact: "Kact", "Power Valve and Actuator Gain", "ft/s/ft-lb", Positive;
        kt: "Kt", "Piston Ram Stiffness", "lb/ft", Positive;
        r: "R", "Moment Arm of Actuator Ram from Gimbal", "feet", Positive;
        ie: "Ie", "Engine Inertia about Gimbal", "ft-lb-s^2", Positive;
        be: "Be", "Engine Viscous Damping", "ft-lb-sec", NonNegative;
        kb: "Kb", "Engine Gimbal Bearing Spring Constant", "ft-lb/rad", NonNegative;
        kl: "Kl", "Engine Mount Structural Stiffness", "lb/ft", Positive;
        tc: "Tc", "Different. Pressure Feedbk Time Constant", "seconds", Positive;
        kdpf: "Kdpf", "Differ Pressure Feedbk Linearizat. Gain", "ft-lb/lb", NonNegative;
        kfb: "Kfb", "Position Feedback Gain", "rad/feet", Positive;
    }
}

param_set! {
    /// Electro-mechanical actuator, model A (Flixan §4.3.4, eqs. 4.3.4.1–4.3.4.7).
    ///
    /// The seed prints no data set of this type.
    EmaAParams {
        imd: "Imd", "Include Motor and Amplifier Dynamics, (0=no, 1=yes)", "-", Flag;
        jm: "Jm", "Motor Shaft Inertia", "ft-lb-sec^2", Positive;
        kmd: "Kmd", "Motor Viscous Damping Coefficient", "ft-lb/rad/sec", NonNegative;
        gt: "Gt", "Motor Mechanical Conversion Efficiency Factor", "-", Positive;
        n: "N", "Gear Ratio", "-", Positive;
        km: "Km", "Spring Constant of Actuator/Engine Flexion Attachment", "lb/ft", Positive;
        r: "R", "Actuator Moment Arm from Engine Pivot", "ft", Positive;
        je: "Je", "Engine Load Inertia", "ft-lb-sec^2", Positive;
        fv: "Fv", "Engine Bearing Viscous Friction", "ft-lb/rad/sec", NonNegative;
        ksp: "Ksp", "Engine Bearing Spring Constant", "ft-lb/rad", NonNegative;
        gv: "Gv", "Position to Voltage Conversion Constant", "volt/count", Positive;
        gp: "Gp", "Input Angle Command Conversion Constant", "count/rad", Positive;
        kpl: "Kpl", "Position Feedback Gain from the Load", "counts/rad", NonNegative;
        bi: "Bi", "Sensor Bias", "rad/rad", NonNegative;
        kpm: "Kpm", "Position Feedback Gain from the Motor", "counts/rad", NonNegative;
        kv: "Kv", "Rate Feedback Gain", "volts/(rad/sec)", NonNegative;
        ka: "Ka", "Amplifier Gain", "volts/volt", Positive;
        ta: "Ta", "Amplifier Time Constant", "sec", Positive;
        kt: "Kt", "Motor Current to Torque Constant", "ft-lb/amps", Positive;
        rm: "Rm", "Motor Winding Resistance", "ohms", Positive;
        tm: "Tm", "Motor Time Constant", "sec", Positive;
        kemf: "Kemf", "Motor Back-EMF Gain", "volt/rad/sec", NonNegative;
    }
}

param_set! {
    /// Electro-mechanical actuator, model B (Flixan §4.3.5).
    EmaBParams {
        kpl: "Kpl", "Position Error Loop Gain", "Volt/ft", Positive;
        krf: "Krf", "Rate Feedback Gain", "Volt/ft/sec", NonNegative;
        ki: "Ki", "Position Error Integral Gain", "Volt/ft-sec", NonNegative;
        wm: "Wm", "Servo Motor Bandwidth", "rad/sec", Positive;
        kv: "Kv", "Servo Motor Torque Gain", "ft-lb/volt", Positive;
        jm: "Jm", "Motor Rotor Moment of Inertia", "ft-lb-sec^2", Positive;
        ngr: "Ngr", "Gear Ratio (Motor Turns/ Screw Turns)", "-", Positive;
        nscr: "Nscr", "Screw Ratio (Piston Extension/Screw Turns)", "ft/rad", Positive;
        kgs: "Kgs", "Motor Gear Stiffness", "ft-lb/rad", Positive;
        kmfr: "Kmfr", "Motor/ Gear Friction", "ft-lb/rad/sec", NonNegative;
        kdmp: "Kdmp", "Shaft Damping Friction", "ft-lb/rad/sec", NonNegative;
        keff: "Keff", "Gear Effectiveness Coefficient", "-", Positive;
        ja: "Ja", "Gear plus Screw Inertia", "ft-lb-sec^2", Positive;
        kact: "Kact", "Actuator Stiffness (Piston+Electric)", "lb/ft", Positive;
        klod: "Klod", "Load Stiffness, (Con. Surface or Nozzle)", "lb/ft", Positive;
        kbck: "Kbck", "Vehicle Backup Structure Stiffness", "lb/ft", Positive;
        r: "R", "Moment Arm of Actuator Shaft from Gimbal", "feet", Positive;
        je: "Je", "Load Inertia about the Gimbal", "ft-lb-sec^2", Positive;
        be: "Be", "Aero-Surface Bearing Viscous Damping", "ft-lb-sec", NonNegative;
        kg: "Kg", "Aero-Surface Bearing Spring Constant", "ft-lb/rad", NonNegative;
    }
}

/// The optional compensator C(s) in the servo's forward loop (Flixan §4.2).
/// Both orders are unit-gain at DC.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Compensator {
    /// No compensation (`0`).
    #[default]
    None,
    /// `(τn·s + 1)/(τd·s + 1)` (`1, τn, τd`).
    FirstOrder {
        /// Numerator time constant τn, s (>= 0).
        tau_n_s: f64,
        /// Denominator time constant τd, s (> 0).
        tau_d_s: f64,
    },
    /// `(ωd²/ωn²)·(s² + 2ζn·ωn·s + ωn²)/(s² + 2ζd·ωd·s + ωd²)`
    /// (`2, ζn, ωn, ζd, ωd`).
    SecondOrder {
        /// Numerator damping ζn (>= 0).
        zeta_n: f64,
        /// Numerator frequency ωn, rad/s (> 0).
        wn_rad_s: f64,
        /// Denominator damping ζd (> 0).
        zeta_d: f64,
        /// Denominator frequency ωd, rad/s (> 0).
        wd_rad_s: f64,
    },
}

impl Compensator {
    /// Number of states the compensator adds (0, 1 or 2).
    pub fn order(&self) -> usize {
        match self {
            Compensator::None => 0,
            Compensator::FirstOrder { .. } => 1,
            Compensator::SecondOrder { .. } => 2,
        }
    }

    /// The row as written in a Flixan data set: `0`, `1, τn, τd` or
    /// `2, ζn, ωn, ζd, ωd`.
    pub fn inp_value(&self) -> String {
        match *self {
            Compensator::None => "0".to_string(),
            Compensator::FirstOrder { tau_n_s, tau_d_s } => format!("1, {tau_n_s}, {tau_d_s}"),
            Compensator::SecondOrder {
                zeta_n,
                wn_rad_s,
                zeta_d,
                wd_rad_s,
            } => format!("2, {zeta_n}, {wn_rad_s}, {zeta_d}, {wd_rad_s}"),
        }
    }

    /// Checks the coefficients; returns the name of the first bad one and
    /// what it must be.
    pub fn check(&self) -> Result<(), (&'static str, &'static str, f64)> {
        let bad = |name, rule: Rule, v: f64| {
            if rule.admits(v) {
                Ok(())
            } else {
                Err((name, rule.expectation(), v))
            }
        };
        match *self {
            Compensator::None => Ok(()),
            Compensator::FirstOrder { tau_n_s, tau_d_s } => {
                bad("tau_n", Rule::NonNegative, tau_n_s)?;
                bad("tau_d", Rule::Positive, tau_d_s)
            }
            Compensator::SecondOrder {
                zeta_n,
                wn_rad_s,
                zeta_d,
                wd_rad_s,
            } => {
                bad("zeta_n", Rule::NonNegative, zeta_n)?;
                bad("wn", Rule::Positive, wn_rad_s)?;
                bad("zeta_d", Rule::Positive, zeta_d)?;
                bad("wd", Rule::Positive, wd_rad_s)
            }
        }
    }
}

/// The parameters of one actuator, of any of the five types.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ActuatorParams {
    /// Simple generic model.
    Simple(SimpleParams),
    /// Hydraulic model A.
    HydraulicA(HydraulicAParams),
    /// Hydraulic model B.
    HydraulicB(HydraulicBParams),
    /// Electro-mechanical model A.
    EmaA(EmaAParams),
    /// Electro-mechanical model B.
    EmaB(EmaBParams),
}

impl ActuatorParams {
    /// The actuator type.
    pub fn kind(&self) -> ActuatorKind {
        match self {
            ActuatorParams::Simple(_) => ActuatorKind::SimpleGeneric,
            ActuatorParams::HydraulicA(_) => ActuatorKind::HydraulicA,
            ActuatorParams::HydraulicB(_) => ActuatorKind::HydraulicB,
            ActuatorParams::EmaA(_) => ActuatorKind::ElectromechanicalA,
            ActuatorParams::EmaB(_) => ActuatorKind::ElectromechanicalB,
        }
    }

    /// Builds the parameters of `kind` from values in `kind.specs()` order.
    /// Returns `None` if the number of values is wrong.
    pub fn from_values(kind: ActuatorKind, values: &[f64]) -> Option<ActuatorParams> {
        if values.len() != kind.specs().len() {
            return None;
        }
        Some(match kind {
            ActuatorKind::SimpleGeneric => {
                ActuatorParams::Simple(SimpleParams::from_values(values))
            }
            ActuatorKind::HydraulicA => {
                ActuatorParams::HydraulicA(HydraulicAParams::from_values(values))
            }
            ActuatorKind::HydraulicB => {
                ActuatorParams::HydraulicB(HydraulicBParams::from_values(values))
            }
            ActuatorKind::ElectromechanicalA => {
                ActuatorParams::EmaA(EmaAParams::from_values(values))
            }
            ActuatorKind::ElectromechanicalB => {
                ActuatorParams::EmaB(EmaBParams::from_values(values))
            }
        })
    }

    /// The values in `self.kind().specs()` order.
    pub fn values(&self) -> Vec<f64> {
        match self {
            ActuatorParams::Simple(p) => p.values(),
            ActuatorParams::HydraulicA(p) => p.values(),
            ActuatorParams::HydraulicB(p) => p.values(),
            ActuatorParams::EmaA(p) => p.values(),
            ActuatorParams::EmaB(p) => p.values(),
        }
    }
}
