//! The equations of motion of the five actuator types, assembled into a
//! continuous state space with inputs `[δc, TL]` and outputs `[δ, δ̇, δ̈]`.
//!
//! Every model is written the same way: a core system `ẋ = A0·x + B0·u + g·ef`
//! whose servo is driven by the compensated error `ef = C(s)·e`, with the
//! error `e = Ec·x + Eu·u` a linear function of the core states and inputs.
//! [`assemble`] closes the loop through the compensator and appends its states
//! last, as the printed Flixan systems do. The δ̈ output row of C and D is the
//! δ̇ row of A and B (Flixan prints it that way).

use actemu_lti::{DMatrix, StateSpace, StateSpaceError};
use nalgebra::DVector;

use crate::params::{
    Compensator, EmaAParams, EmaBParams, HydraulicAParams, HydraulicBParams, SimpleParams,
};
use crate::physical::{PhysicalPoint, PhysicalSite};

/// The derived series stiffnesses of a model, where it has them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stiffness {
    /// Total stiffness KT: actuator, load and backup in series, lb/ft.
    pub kt: f64,
    /// Load plus backup stiffness KL (what the position sensor cannot see), lb/ft.
    pub kl: f64,
}

impl Stiffness {
    /// `1/KT = 1/Kact + 1/Klod + 1/Kbck`, `1/KL = 1/Klod + 1/Kbck`
    /// (Flixan §4.3.1, eq. 4.3.5.6).
    pub fn series(kact: f64, klod: f64, kbck: f64) -> Stiffness {
        Stiffness {
            kt: 1.0 / (1.0 / kact + 1.0 / klod + 1.0 / kbck),
            kl: 1.0 / (1.0 / klod + 1.0 / kbck),
        }
    }
}

/// The load (hinge) dynamics of a model, `J·δ̈ = … − B·δ̇ − K·δ + TL`; used
/// for the float (zero actuator torque) variant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hinge {
    /// Load inertia about the hinge.
    pub inertia: f64,
    /// Hinge viscous damping.
    pub damping: f64,
    /// Hinge bearing spring constant.
    pub spring: f64,
}

/// A model's core dynamics before the compensator closes the loop.
pub(crate) struct Core {
    pub a0: DMatrix<f64>,
    pub b0: DMatrix<f64>,
    /// Where the compensated servo signal enters the core states.
    pub g: DVector<f64>,
    /// The servo error as a function of the core states…
    pub ec: DVector<f64>,
    /// …and of the inputs `[δc, TL]`.
    pub eu: [f64; 2],
    pub states: Vec<&'static str>,
    pub delta: usize,
    pub delta_dot: usize,
    /// Where the physical mode's non-linearities act (the hinge's are the
    /// runtime's, along the TL column every model has).
    pub sites: Vec<CoreSite>,
}

/// A [`PhysicalSite`] on the core states, its signal possibly through the
/// compensated servo signal `ef` (known only once [`assemble`] closed the
/// loop).
pub(crate) struct CoreSite {
    pub point: PhysicalPoint,
    pub x: DVector<f64>,
    pub u: [f64; 2],
    /// The weight of `ef` in the signal.
    pub ef: f64,
    pub after: Option<(PhysicalPoint, f64)>,
    pub column: DVector<f64>,
    pub bound: bool,
    pub rate_state: Option<usize>,
}

impl CoreSite {
    /// A site at `point` on `n0` core states with every weight zero.
    fn new(point: PhysicalPoint, n0: usize) -> CoreSite {
        CoreSite {
            point,
            x: DVector::zeros(n0),
            u: [0.0; 2],
            ef: 0.0,
            after: None,
            column: DVector::zeros(n0),
            bound: false,
            rate_state: None,
        }
    }

    /// A friction site: the signal is the rate state `rate`, the column
    /// `1/inertia` on it (a torque on that inertia).
    fn rate(point: PhysicalPoint, n0: usize, rate: usize, inertia: f64) -> CoreSite {
        let mut s = CoreSite::new(point, n0);
        s.x[rate] = 1.0;
        s.column[rate] = 1.0 / inertia;
        s.rate_state = Some(rate);
        s
    }
}

/// The assembled model and where δ and δ̇ are in its state vector.
pub(crate) struct Assembled {
    pub ss: StateSpace,
    pub delta: usize,
    pub delta_dot: usize,
    pub sites: Vec<PhysicalSite>,
}

pub(crate) const INPUT_NAMES: [&str; 2] = [
    "Load Deflection Command (Delta_com), (rad)",
    "External Load Torque (Tl), (ft-lb)",
];

pub(crate) const OUTPUT_NAMES: [&str; 3] = [
    "Load Rotation at Gimbal (Delta) (rad)",
    "Load Rate at Gimbal (Delta-dot) (rad/sec)",
    "Load Accelerat. (Delta-dot-dot) (rad/sec^2)",
];

/// Closes the servo loop through the compensator (Flixan §4.2) and builds
/// the state space. Compensator states come last.
///
/// # Errors
/// A non-finite entry (the parameters overflowed), as the
/// [`StateSpaceError`] of the system.
pub(crate) fn assemble(core: Core, comp: &Compensator) -> Result<Assembled, StateSpaceError> {
    let n0 = core.a0.nrows();
    let nc = comp.order();
    let n = n0 + nc;
    let mut a = DMatrix::zeros(n, n);
    let mut b = DMatrix::zeros(n, 2);
    a.view_mut((0, 0), (n0, n0)).copy_from(&core.a0);
    b.view_mut((0, 0), (n0, 2)).copy_from(&core.b0);

    // ef = k_e·e + Σ k_x·xc: the direct feed-through of e and the
    // compensator output weights, per order.
    let (k_e, comp_out): (f64, Vec<(usize, f64)>) = match *comp {
        Compensator::None => (1.0, vec![]),
        Compensator::FirstOrder { tau_n_s, tau_d_s } => {
            // τd·ẋ = −x + (1 − τn/τd)·e,  ef = x + (τn/τd)·e
            let r = tau_n_s / tau_d_s;
            let c = n0;
            a[(c, c)] = -1.0 / tau_d_s;
            for j in 0..n0 {
                a[(c, j)] = (1.0 - r) / tau_d_s * core.ec[j];
            }
            for (k, eu) in core.eu.iter().enumerate() {
                b[(c, k)] = (1.0 - r) / tau_d_s * eu;
            }
            (r, vec![(c, 1.0)])
        }
        Compensator::SecondOrder {
            zeta_n,
            wn_rad_s,
            zeta_d,
            wd_rad_s,
        } => {
            // ẋ1 = −a2·x2 + b2·e,  ẋ2 = x1 − a1·x2 + b1·e,
            // ef = (ωd²/ωn²)·(x2 + e)
            let a1 = 2.0 * zeta_d * wd_rad_s;
            let a2 = wd_rad_s * wd_rad_s;
            let b1 = 2.0 * (zeta_n * wn_rad_s - zeta_d * wd_rad_s);
            let b2 = wn_rad_s * wn_rad_s - wd_rad_s * wd_rad_s;
            let k = (wd_rad_s * wd_rad_s) / (wn_rad_s * wn_rad_s);
            let (x1, x2) = (n0, n0 + 1);
            a[(x1, x2)] = -a2;
            a[(x2, x1)] = 1.0;
            a[(x2, x2)] = -a1;
            for j in 0..n0 {
                a[(x1, j)] = b2 * core.ec[j];
                a[(x2, j)] = b1 * core.ec[j];
            }
            for (kk, eu) in core.eu.iter().enumerate() {
                b[(x1, kk)] = b2 * eu;
                b[(x2, kk)] = b1 * eu;
            }
            (k, vec![(x2, k)])
        }
    };

    for i in 0..n0 {
        let gi = core.g[i];
        if gi == 0.0 {
            continue;
        }
        for j in 0..n0 {
            a[(i, j)] += gi * k_e * core.ec[j];
        }
        for (k, eu) in core.eu.iter().enumerate() {
            b[(i, k)] += gi * k_e * eu;
        }
        for &(c, w) in &comp_out {
            a[(i, c)] += gi * w;
        }
    }

    // ef over the whole state: k_e·(Ec·x + Eu·u) + the compensator output.
    let mut ef_x = vec![0.0; n];
    for (e, ec) in ef_x.iter_mut().zip(core.ec.iter()) {
        *e = k_e * ec;
    }
    for &(c, w) in &comp_out {
        ef_x[c] += w;
    }
    let sites = core
        .sites
        .iter()
        .map(|s| PhysicalSite {
            point: s.point,
            signal_state: (0..n)
                .map(|j| if j < n0 { s.x[j] } else { 0.0 } + s.ef * ef_x[j])
                .collect(),
            signal_input: [
                s.u[0] + s.ef * k_e * core.eu[0],
                s.u[1] + s.ef * k_e * core.eu[1],
            ],
            signal_after: s.after,
            column: (0..n)
                .map(|j| if j < n0 { s.column[j] } else { 0.0 })
                .collect(),
            bound: s.bound,
            rate_state: s.rate_state,
        })
        .collect();

    let (c, d) = outputs(&a, &b, core.delta, core.delta_dot);
    let mut states: Vec<String> = core.states.iter().map(|s| s.to_string()).collect();
    match nc {
        1 => states.push("First Order Compensator State".into()),
        2 => {
            states.push("Second Order Compensator State 1".into());
            states.push("Second Order Compensator State 2".into());
        }
        _ => {}
    }
    let ss = StateSpace::new(a, b, c, d)?.with_names(
        states,
        INPUT_NAMES.iter().map(|s| s.to_string()).collect(),
        OUTPUT_NAMES.iter().map(|s| s.to_string()).collect(),
    )?;
    Ok(Assembled {
        ss,
        delta: core.delta,
        delta_dot: core.delta_dot,
        sites,
    })
}

/// `y = [δ, δ̇, δ̈]`: the δ̈ row is the δ̇ row of A and B.
fn outputs(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    delta: usize,
    delta_dot: usize,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = a.nrows();
    let mut c = DMatrix::zeros(3, n);
    let mut d = DMatrix::zeros(3, 2);
    c[(0, delta)] = 1.0;
    c[(1, delta_dot)] = 1.0;
    c.row_mut(2).copy_from(&a.row(delta_dot));
    d.row_mut(2).copy_from(&b.row(delta_dot));
    (c, d)
}

/// The float variant of a model: the actuator exerts no torque on the load,
/// which moves only under TL against the hinge spring and damping
/// (`J·δ̈ = TL − B·δ̇ − K·δ`). The state vector is the same as the nominal
/// model's, so switching between the two never jumps the state; the servo's
/// own states keep integrating (they still see δ through their sensors).
pub(crate) fn float_variant(
    ss: &StateSpace,
    delta: usize,
    delta_dot: usize,
    h: Hinge,
) -> Result<StateSpace, StateSpaceError> {
    let mut a = ss.a().clone();
    let mut b = ss.b().clone();
    a.row_mut(delta_dot).fill(0.0);
    b.row_mut(delta_dot).fill(0.0);
    a[(delta_dot, delta)] = -h.spring / h.inertia;
    a[(delta_dot, delta_dot)] = -h.damping / h.inertia;
    b[(delta_dot, 1)] = 1.0 / h.inertia;
    let (c, d) = outputs(&a, &b, delta, delta_dot);
    StateSpace::new(a, b, c, d)?.with_names(
        ss.state_names().to_vec(),
        ss.input_names().to_vec(),
        ss.output_names().to_vec(),
    )
}

fn zeros(n: usize) -> (DMatrix<f64>, DMatrix<f64>, DVector<f64>, DVector<f64>) {
    (
        DMatrix::zeros(n, n),
        DMatrix::zeros(n, 2),
        DVector::zeros(n),
        DVector::zeros(n),
    )
}

/// Simple generic model (§4.3.1), states `[xp, δ, δ̇]`.
///
/// `ẋp = Ka·Ksv·C(s)[Kc·δc − Kfb·xfb]` with the sensor reading
/// `xfb = (KT/KL)·xp + (1 − KT/KL)·R·δ`, and
/// `Jl·δ̈ = R·KT·(xp − R·δ) − Kg·δ − Bg·δ̇ + TL`.
pub(crate) fn simple(p: &SimpleParams) -> Core {
    let s = Stiffness::series(p.kact, p.klod, p.kbck);
    let ratio = s.kt / s.kl;
    let (mut a0, mut b0, mut g, mut ec) = zeros(3);
    let (xp, d, dd) = (0, 1, 2);
    a0[(d, dd)] = 1.0;
    a0[(dd, xp)] = p.r * s.kt / p.jl;
    a0[(dd, d)] = -(p.kg + p.r * p.r * s.kt) / p.jl;
    a0[(dd, dd)] = -p.bg / p.jl;
    b0[(dd, 1)] = 1.0 / p.jl;
    g[xp] = p.ka * p.ksv;
    ec[xp] = -p.kfb * ratio;
    ec[d] = -p.kfb * (1.0 - ratio) * p.r;
    // The piston rate ẋp = Ka·Ksv·ef: its limit is the valve's flow limit.
    let mut rate = CoreSite::new(PhysicalPoint::PistonRate, 3);
    rate.ef = p.ka * p.ksv;
    rate.column[xp] = 1.0;
    Core {
        sites: vec![rate],
        a0,
        b0,
        g,
        ec,
        eu: [p.kc, 0.0],
        states: vec![
            "Actuator Piston Position (Xp) (feet)",
            "Load Rotation, (Delta) (radians)",
            "Load Rate, (Delta-dot) (rad/sec)",
        ],
        delta: d,
        delta_dot: dd,
    }
}

/// Hydraulic model A (§4.3.2), states `[Pdpf, PL, δ, δ̇]`.
///
/// Modeling decision (the seed leaves it open): the single Km is the series combination of the
/// piston-rod and cylinder-mount springs, so `xp − xc = R·δ + A·PL/Km` and the
/// transducer reads `Vf = Kf·(R·δ + A·PL/Km)`. The dynamic pressure feedback
/// high-pass `τc·s/(τc·s + 1)·PL` is realized with its output as the state,
/// `Ṗdpf = −Pdpf/τc + ṖL`, as model B does. Then
/// `Qv = Kv·(Ka·C(s)[Kc·δc − Vf] − Kdpf·Pdpf)`,
/// `ṖL = (Qv − Cl·PL − A·R·δ̇)/(Vt/(4·BM) + A²/Km)` (eq. 4.3.2.9) and
/// `Ie·δ̈ = R·A·PL + TL − Fv·δ̇ − Ksp·δ` (eq. 4.3.2.11).
pub(crate) fn hydraulic_a(p: &HydraulicAParams) -> Core {
    let cap = p.vt / (4.0 * p.bm) + p.a * p.a / p.km;
    let (mut a0, mut b0, mut g, mut ec) = zeros(4);
    let (pd, pl, d, dd) = (0, 1, 2, 3);
    a0[(pl, pd)] = -p.kv * p.kdpf / cap;
    a0[(pl, pl)] = -p.cl / cap;
    a0[(pl, dd)] = -p.a * p.r / cap;
    g[pl] = p.kv * p.ka / cap;
    for j in 0..4 {
        a0[(pd, j)] = a0[(pl, j)];
    }
    a0[(pd, pd)] += -1.0 / p.tc;
    g[pd] = g[pl];
    a0[(d, dd)] = 1.0;
    a0[(dd, pl)] = p.r * p.a / p.ie;
    a0[(dd, d)] = -p.ksp / p.ie;
    a0[(dd, dd)] = -p.fv / p.ie;
    b0[(dd, 1)] = 1.0 / p.ie;
    ec[pl] = -p.kf * p.a / p.km;
    ec[d] = -p.kf * p.r;
    // Qv = Kv·(Ka·ef − Kdpf·Pdpf) enters ṖL (and Ṗdpf, which follows ṖL)
    // through 1/cap (eq. 4.3.2.9).
    let mut flow = CoreSite::new(PhysicalPoint::ValveFlow, 4);
    flow.x[pd] = -p.kv * p.kdpf;
    flow.ef = p.kv * p.ka;
    flow.column[pl] = 1.0 / cap;
    flow.column[pd] = 1.0 / cap;
    // The relief valve bounds PL; the DPF state moves with it.
    let mut relief = CoreSite::new(PhysicalPoint::LoadPressure, 4);
    relief.x[pl] = 1.0;
    relief.column[pl] = 1.0;
    relief.column[pd] = 1.0;
    relief.bound = true;
    Core {
        sites: vec![flow, relief],
        a0,
        b0,
        g,
        ec,
        eu: [p.kc, 0.0],
        states: vec![
            "Dynamic Pressure Feedback (Pdpf), (lb/ft^2)",
            "Load Pressure (PL), (lb/ft^2)",
            "Engine Rotation, (Delta) (radians)",
            "Engine Rate, (Delta-dot) (rad/sec)",
        ],
        delta: d,
        delta_dot: dd,
    }
}

/// Hydraulic model B (§4.3.3), states `[TD, xr, δ, δ̇]`.
///
/// As the printed Shuttle Elevon system settles it: KT is the piston ram
/// stiffness Kt as given (no series combination) and KL = Kl;
/// `FL = Kt·(xr − R·δ)`, `δfb = Kfb·(R·δ + FL/Kl)`,
/// `ẋr = Kact·(Kav·C(s)[δc − δfb] − TD)`, the DPF torque state
/// `ṪD = −TD/τc + Kdpf·ḞL`, and `Ie·δ̈ = −Be·δ̇ − (Kb + R²·Kt)·δ + TL + R·Kt·xr`.
pub(crate) fn hydraulic_b(p: &HydraulicBParams) -> Core {
    let ratio = p.kt / p.kl;
    let (mut a0, mut b0, mut g, mut ec) = zeros(4);
    let (td, xr, d, dd) = (0, 1, 2, 3);
    a0[(xr, td)] = -p.kact;
    g[xr] = p.kact * p.kav;
    // ḞL = Kt·(ẋr − R·δ̇)
    let kk = p.kdpf * p.kt;
    a0[(td, td)] = -1.0 / p.tc + kk * a0[(xr, td)];
    a0[(td, dd)] = -kk * p.r;
    g[td] = kk * g[xr];
    a0[(d, dd)] = 1.0;
    a0[(dd, xr)] = p.r * p.kt / p.ie;
    a0[(dd, d)] = -(p.kb + p.r * p.r * p.kt) / p.ie;
    a0[(dd, dd)] = -p.be / p.ie;
    b0[(dd, 1)] = 1.0 / p.ie;
    ec[xr] = -p.kfb * ratio;
    ec[d] = -p.kfb * p.r * (1.0 - ratio);
    // The ram rate ẋr = Kact·(Kav·ef − TD) is the valve flow over the piston
    // area; the DPF torque follows ḞL = Kt·(ẋr − R·δ̇).
    let mut rate = CoreSite::new(PhysicalPoint::RamRate, 4);
    rate.x[td] = -p.kact;
    rate.ef = p.kact * p.kav;
    rate.column[xr] = 1.0;
    rate.column[td] = kk;
    // The relief bounds FL = Kt·(xr − R·δ) by moving xr (and TD with ḞL).
    let mut relief = CoreSite::new(PhysicalPoint::RamForce, 4);
    relief.x[xr] = p.kt;
    relief.x[d] = -p.kt * p.r;
    relief.column[xr] = 1.0;
    relief.column[td] = kk;
    relief.bound = true;
    Core {
        sites: vec![rate, relief],
        a0,
        b0,
        g,
        ec,
        eu: [1.0, 0.0],
        states: vec![
            "Differential Pressure Feedback Torque (TD), (ft-lb)",
            "Actuator Ram Position (Xr), (feet)",
            "Engine Rotation, (Delta) (radians)",
            "Engine Rate, (Delta-dot) (rad/sec)",
        ],
        delta: d,
        delta_dot: dd,
    }
}

/// Electro-mechanical model A (§4.3.4), states `[Θ, Θ̇, δ, δ̇]`, plus
/// `[Vo, Tm]` when the motor and amplifier dynamics are included.
///
/// Eqs. 4.3.4.1–4.3.4.7 as printed: `xf = R·(Θ/N − δ)`,
/// `Jm·Θ̈ = Tm − Kmd·Θ̇ − (Gt/N)·Km·R·xf`, `Je·δ̈ = −Fv·δ̇ − Ksp·δ + TL + Km·R·xf`,
/// `Ve = Gv·(Gp·δc − Kpl·(δ + Bi·xf) − Kpm·Θ)`, `Vi = C(s)·Ve − Kv·Θ̇`,
/// `Vo = Ka/(τa·s + 1)·Vi`, `Tm = (Kt/Rm)/(τm·s + 1)·(Vo − Kemf·Θ̇)`. Without
/// the dynamics (Imd = 0) the two lags are algebraic.
pub(crate) fn ema_a(p: &EmaAParams) -> Core {
    let dynamics = p.imd == 1.0;
    let n = if dynamics { 6 } else { 4 };
    let (mut a0, mut b0, mut g, mut ec) = zeros(n);
    let (th, thd, d, dd) = (0, 1, 2, 3);
    // Torque of the flexion spring on the motor side and on the load:
    // xf = R·Θ/N − R·δ.
    let xf_th = p.r / p.n;
    let xf_d = -p.r;
    a0[(th, thd)] = 1.0;
    a0[(thd, th)] = -(p.gt / p.n) * p.km * p.r * xf_th / p.jm;
    a0[(thd, d)] = -(p.gt / p.n) * p.km * p.r * xf_d / p.jm;
    a0[(thd, thd)] = -p.kmd / p.jm;
    a0[(d, dd)] = 1.0;
    a0[(dd, th)] = p.km * p.r * xf_th / p.je;
    a0[(dd, d)] = (p.km * p.r * xf_d - p.ksp) / p.je;
    a0[(dd, dd)] = -p.fv / p.je;
    b0[(dd, 1)] = 1.0 / p.je;
    let kmot = p.kt / p.rm;
    if dynamics {
        let (vo, tm) = (4, 5);
        a0[(thd, tm)] = 1.0 / p.jm;
        // τa·V̇o = −Vo + Ka·(ef − Kv·Θ̇)
        a0[(vo, vo)] = -1.0 / p.ta;
        a0[(vo, thd)] = -p.ka * p.kv / p.ta;
        g[vo] = p.ka / p.ta;
        // τm·Ṫm = −Tm + (Kt/Rm)·(Vo − Kemf·Θ̇)
        a0[(tm, tm)] = -1.0 / p.tm;
        a0[(tm, vo)] = kmot / p.tm;
        a0[(tm, thd)] = -kmot * p.kemf / p.tm;
    } else {
        // Tm = (Kt/Rm)·(Ka·(ef − Kv·Θ̇) − Kemf·Θ̇)
        a0[(thd, thd)] += -kmot * (p.ka * p.kv + p.kemf) / p.jm;
        g[thd] = kmot * p.ka / p.jm;
    }
    ec[th] = -p.gv * (p.kpl * p.bi * xf_th + p.kpm);
    ec[d] = -p.gv * p.kpl * (1.0 + p.bi * xf_d);
    // Vo = Ka·Vi with Vi = ef − Kv·Θ̇; the current (Vo − Kemf·Θ̇)/Rm makes
    // the torque Kt·I (eqs. 4.3.4.6–4.3.4.7).
    let mut volt = CoreSite::new(PhysicalPoint::AmplifierVoltage, n);
    let mut amps = CoreSite::new(PhysicalPoint::MotorCurrent, n);
    if dynamics {
        let (vo, tm) = (4, 5);
        // The amplifier rails limit what drives its lag, Ka·Vi, so Vo
        // stays within them (a bound on the state Vo instead would let the
        // motor lag see Vo beyond the rails within a sub-step).
        volt.x[thd] = -p.ka * p.kv;
        volt.ef = p.ka;
        volt.column[vo] = 1.0 / p.ta;
        amps.x[vo] = 1.0 / p.rm;
        amps.x[thd] = -p.kemf / p.rm;
        amps.column[tm] = p.kt / p.tm;
    } else {
        volt.x[thd] = -p.ka * p.kv;
        volt.ef = p.ka;
        volt.column[thd] = kmot / p.jm;
        amps.x[thd] = -(p.ka * p.kv + p.kemf) / p.rm;
        amps.ef = p.ka / p.rm;
        amps.after = Some((PhysicalPoint::AmplifierVoltage, 1.0 / p.rm));
        amps.column[thd] = p.kt / p.jm;
    }
    let sites = vec![
        volt,
        amps,
        CoreSite::rate(PhysicalPoint::MotorRate, n, thd, p.jm),
    ];
    let mut states = vec![
        "Motor Rotation Angle (Theta), (rad)",
        "Motor Rate (Theta-dot), (rad/sec)",
        "Engine Rotation, (Delta) (radians)",
        "Engine Rate, (Delta-dot) (rad/sec)",
    ];
    if dynamics {
        states.push("Amplifier Output Voltage (Vo), (volt)");
        states.push("Motor Torque (Tm), (ft-lb)");
    }
    Core {
        a0,
        b0,
        g,
        ec,
        eu: [p.gv * p.gp, 0.0],
        sites,
        states,
        delta: d,
        delta_dot: dd,
    }
}

/// Electro-mechanical model B (§4.3.5), states `[θ, θ̇, δ, δ̇, μ, μ̇, ∫e]`.
///
/// As the printed rudder system settles it: KT and KL as in the simple
/// model; `FL = KT·(Nscr·θ − R·δ)`; the position error is
/// `e = R·δc − xfb` with `xfb = (KT/KL)·Nscr·θ + (1 − KT/KL)·R·δ` (eq. 4.3.5.5,
/// first form); `Ja·θ̈ = Keff·Kgs·ε − Nscr·FL − Kdmp·θ̇` with `ε = μ/Ngr − θ`;
/// `Je·δ̈ = R·FL − Be·δ̇ − Kg·δ + TL`;
/// `μ̈ = −Wm·μ̇ + (Kv·vi − Kgs·ε/Ngr − Kmfr·ε̇)/Jm`.
/// Modeling decision (the seed leaves it open): the rate feedback Krf multiplies the motor rate and
/// the compensator filters the whole PI output:
/// `vi = C(s)[Kpl·e + Ki·∫e] − Krf·μ̇`.
pub(crate) fn ema_b(p: &EmaBParams) -> Core {
    let s = Stiffness::series(p.kact, p.klod, p.kbck);
    let ratio = s.kt / s.kl;
    let (mut a0, mut b0, mut g, mut ec) = zeros(7);
    let (th, thd, d, dd, mu, mud, ie) = (0, 1, 2, 3, 4, 5, 6);
    a0[(th, thd)] = 1.0;
    a0[(thd, th)] = -(p.keff * p.kgs + p.nscr * p.nscr * s.kt) / p.ja;
    a0[(thd, thd)] = -p.kdmp / p.ja;
    a0[(thd, d)] = p.nscr * s.kt * p.r / p.ja;
    a0[(thd, mu)] = p.keff * p.kgs / (p.ngr * p.ja);
    a0[(d, dd)] = 1.0;
    a0[(dd, th)] = s.kt * p.nscr * p.r / p.je;
    a0[(dd, d)] = -(s.kt * p.r * p.r + p.kg) / p.je;
    a0[(dd, dd)] = -p.be / p.je;
    b0[(dd, 1)] = 1.0 / p.je;
    a0[(mu, mud)] = 1.0;
    a0[(mud, th)] = p.kgs / (p.ngr * p.jm);
    a0[(mud, mu)] = -p.kgs / (p.ngr * p.ngr * p.jm);
    a0[(mud, thd)] = p.kmfr / p.jm;
    a0[(mud, mud)] = -p.wm - p.kmfr / (p.ngr * p.jm) - p.kv * p.krf / p.jm;
    g[mud] = p.kv / p.jm;
    // ∫e: ė = R·δc − xfb
    a0[(ie, th)] = -p.nscr * ratio;
    a0[(ie, d)] = -p.r * (1.0 - ratio);
    b0[(ie, 0)] = p.r;
    ec[th] = p.kpl * a0[(ie, th)];
    ec[d] = p.kpl * a0[(ie, d)];
    ec[ie] = p.ki;
    // The controller output vi = ef − Krf·μ̇ drives the motor as Kv·vi
    // (eq. 4.3.5.1); the current amplifier (Simulink Kamp, Alim) limits it.
    let mut vi = CoreSite::new(PhysicalPoint::ControllerOutput, 7);
    vi.x[mud] = -p.krf;
    vi.ef = 1.0;
    vi.column[mud] = p.kv / p.jm;
    // ε = μ/Ngr − θ in the gear spring: Keff·Kgs·ε on the screw (4.3.5.3),
    // −Kgs·ε/Ngr on the motor (4.3.5.1).
    let mut gear = CoreSite::new(PhysicalPoint::GearDeflection, 7);
    gear.x[mu] = 1.0 / p.ngr;
    gear.x[th] = -1.0;
    gear.column[thd] = p.keff * p.kgs / p.ja;
    gear.column[mud] = -p.kgs / (p.ngr * p.jm);
    Core {
        sites: vec![
            vi,
            gear,
            // −Kc·sign(μ̇) (eq. 4.3.5.1) and −Kc·sign(θ̇) (eq. 4.3.5.3).
            CoreSite::rate(PhysicalPoint::MotorRate, 7, mud, p.jm),
            CoreSite::rate(PhysicalPoint::ScrewRate, 7, thd, p.ja),
        ],
        a0,
        b0,
        g,
        ec,
        eu: [p.kpl * p.r, 0.0],
        states: vec![
            "Screw Gear Rotation Angle (theta), (rad)",
            "Screw Gear Rate (theta-dot) (rad/sec)",
            "Gimbal Deflection (Delta) (rad)",
            "Gimbal Rate (Delta-dot) (rad/sec)",
            "Torque Motor Rot Angle (mu), (radians)",
            "Motor Rot Rate (mu-dot), (radian/sec)",
            "Position Error Integral, (ft-sec)",
        ],
        delta: d,
        delta_dot: dd,
    }
}
