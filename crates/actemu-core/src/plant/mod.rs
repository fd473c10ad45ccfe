//! The discrete plant stepper: `x ← Φx + Γu`, `y = Cx + Du` for one
//! actuator model, in fixed-size storage chosen once at start-up.
//!
//! Every model has two inputs `u = [δc, TL]` and (at least) three outputs
//! `y = [δ, δ̇, δ̈]`. For 4 to 12 states the matrices live, column-major, in
//! const-generic arrays (`[[f64; N]; N]`, one boxed kernel per channel), so
//! the loops have compile-time bounds and the compiler unrolls and
//! vectorises them; 3-state models run zero-padded in the 4-state kernel;
//! other sizes fall back to flat pre-allocated row-major storage. One
//! `match` per step selects the kernel. Measured in `bench/plant_step.rs`
//! against hand-written fixed-size matvecs of the same size.

use actemu_lti::Discrete;

mod batch;
mod channel_plant;
mod nonlinear;

pub(crate) use batch::LaneIo;
pub use batch::{PlantBatch, PlantBatchError};
pub(crate) use channel_plant::ChannelPlant;
pub use channel_plant::{ChannelPlantSpec, PhysicalSpec};
pub use nonlinear::{
    Law, MAX_SUBSTEP_PHASE, MAX_SUBSTEPS, NonlinearError, NonlinearPlant, Nonlinearities, Site,
    hinge_sites, positive_parameter, substep_count,
};

/// What the caller hands the core for one channel: the discretized model,
/// optionally its float (zero servo forward gain) variant over the same state
/// vector, and where δ and δ̇ live in that state vector.
///
/// The float variant must use the same states in the same order as the
/// nominal model, so switching between them never jumps the state.
#[derive(Debug, Clone)]
pub struct PlantSpec {
    /// The nominal discretized model, inputs `[δc, TL]`, outputs `[δ, δ̇, δ̈, …]`.
    pub nominal: Discrete,
    /// The float / zero-torque variant (servo loop open), same state vector.
    pub float: Option<Discrete>,
    /// Index of δ in the state vector.
    pub delta_state: usize,
    /// Index of δ̇ in the state vector.
    pub delta_dot_state: usize,
}

/// Why a [`PlantSpec`] cannot be stepped.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlantError {
    /// The model does not have the two inputs `[δc, TL]`.
    #[error("plant.{which} has {got} inputs, expected 2 ([δc, TL])")]
    Inputs {
        /// `"nominal"` or `"float"`.
        which: &'static str,
        /// Inputs found.
        got: usize,
    },
    /// The model has fewer than the three outputs `[δ, δ̇, δ̈]`.
    #[error("plant.{which} has {got} outputs, expected at least 3 ([δ, δ̇, δ̈])")]
    Outputs {
        /// `"nominal"` or `"float"`.
        which: &'static str,
        /// Outputs found.
        got: usize,
    },
    /// The model has no state.
    #[error("plant.nominal has no state")]
    NoStates,
    /// The float variant's state count differs from the nominal model's.
    #[error("plant.float has {got} states, expected {expected} (same state vector as nominal)")]
    FloatStates {
        /// States of the float variant.
        got: usize,
        /// States of the nominal model.
        expected: usize,
    },
    /// The float variant's sample time differs from the nominal model's.
    #[error("plant.float dt_s is {got}, expected {expected}")]
    FloatDt {
        /// dt of the float variant.
        got: f64,
        /// dt of the nominal model.
        expected: f64,
    },
    /// A state index is out of range.
    #[error("plant.{field} = {got} is out of range (model has {n_states} states)")]
    StateIndex {
        /// `"delta_state"` or `"delta_dot_state"`.
        field: &'static str,
        /// The index given.
        got: usize,
        /// The number of states.
        n_states: usize,
    },
    /// `delta_state` and `delta_dot_state` are the same index.
    #[error("plant.delta_state and plant.delta_dot_state are both {0}")]
    SameStateIndex(usize),
    /// The sample time is not finite and positive.
    #[error("plant.nominal dt_s must be finite and > 0 (got {0})")]
    Dt(f64),
}

/// Column-major storage: `phi_t[j]` is column j of Φ, and so on. The
/// kernels then broadcast one state entry at a time against a whole column
/// (vectorised along the rows) instead of loading overlapping pairs of the
/// just-written state, which defeats store-to-load forwarding. The sum for
/// each row is still formed in the order `Γu`, then `Φ[i][0]x[0]`,
/// `Φ[i][1]x[1]`, …, so the result is bit-identical to the row-wise loop.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
struct Mats<const N: usize> {
    phi_t: [[f64; N]; N],
    gamma_t: [[f64; N]; 2],
    c_t: [[f64; 3]; N],
    d_t: [[f64; 3]; 2],
}

// Index loops with compile-time bounds are the point of this kernel.
#[allow(clippy::needless_range_loop)]
impl<const N: usize> Mats<N> {
    fn from_discrete(m: &Discrete) -> Self {
        let mut out = Mats {
            phi_t: [[0.0; N]; N],
            gamma_t: [[0.0; N]; 2],
            c_t: [[0.0; 3]; N],
            d_t: [[0.0; 3]; 2],
        };
        // A model with n < N states is zero-padded: the padding states stay
        // exactly 0 and add exact zeros to every sum.
        let n = m.n_states().min(N);
        for i in 0..n {
            for j in 0..n {
                out.phi_t[j][i] = m.phi()[(i, j)];
            }
            out.gamma_t[0][i] = m.gamma()[(i, 0)];
            out.gamma_t[1][i] = m.gamma()[(i, 1)];
        }
        for r in 0..3 {
            for j in 0..n {
                out.c_t[j][r] = m.c()[(r, j)];
            }
            out.d_t[0][r] = m.d()[(r, 0)];
            out.d_t[1][r] = m.d()[(r, 1)];
        }
        out
    }

    #[inline(always)]
    fn advance(&self, x: &mut [f64; N], u: [f64; 2]) {
        let mut next = [0.0; N];
        for i in 0..N {
            next[i] = self.gamma_t[0][i] * u[0] + self.gamma_t[1][i] * u[1];
        }
        for j in 0..N {
            let xj = x[j];
            let col = &self.phi_t[j];
            for i in 0..N {
                next[i] += col[i] * xj;
            }
        }
        *x = next;
    }

    #[inline(always)]
    fn output(&self, x: &[f64; N], u: [f64; 2]) -> [f64; 3] {
        let mut y = [0.0; 3];
        for r in 0..3 {
            y[r] = self.d_t[0][r] * u[0] + self.d_t[1][r] * u[1];
        }
        for j in 0..N {
            let xj = x[j];
            for r in 0..3 {
                y[r] += self.c_t[j][r] * xj;
            }
        }
        y
    }
}

// The state first and cache-line aligned, so the loop-carried x (stored at
// the end of a step, loaded at the start of the next) never straddles a line.
#[derive(Debug, Clone)]
#[repr(C, align(64))]
struct Fixed<const N: usize> {
    x: [f64; N],
    nominal: Mats<N>,
    float: Option<Mats<N>>,
}

impl<const N: usize> Fixed<N> {
    fn new(spec: &PlantSpec) -> Self {
        Fixed {
            nominal: Mats::from_discrete(&spec.nominal),
            float: spec.float.as_ref().map(Mats::from_discrete),
            x: [0.0; N],
        }
    }
    #[inline(always)]
    fn mats(&self, float: bool) -> &Mats<N> {
        match (&self.float, float) {
            (Some(f), true) => f,
            _ => &self.nominal,
        }
    }
    #[inline(always)]
    fn advance(&mut self, float: bool, u: [f64; 2]) {
        // Split borrow: the matrices are read while the state is written.
        let m = match (&self.float, float) {
            (Some(f), true) => f,
            _ => &self.nominal,
        };
        m.advance(&mut self.x, u);
    }
    // Its own function per N: the dispatch in `Kernel::step` becomes a jump
    // table of tail calls and each kernel gets registers to itself.
    #[inline(never)]
    fn step(&mut self, float: bool, u: [f64; 2]) -> [f64; 3] {
        let m = match (&self.float, float) {
            (Some(f), true) => f,
            _ => &self.nominal,
        };
        m.advance(&mut self.x, u);
        m.output(&self.x, u)
    }
}

/// Flat row-major storage for model sizes without a fixed-size kernel.
#[derive(Debug, Clone)]
struct Flat {
    n: usize,
    /// `[nominal, float]` blocks of `phi (n·n) | gamma (n·2) | c (3·n) | d (6)`.
    mats: Vec<f64>,
    has_float: bool,
    x: Vec<f64>,
    next: Vec<f64>,
}

impl Flat {
    fn block_len(n: usize) -> usize {
        n * n + 2 * n + 3 * n + 6
    }
    fn push_block(mats: &mut Vec<f64>, m: &Discrete) {
        let n = m.n_states();
        for i in 0..n {
            for j in 0..n {
                mats.push(m.phi()[(i, j)]);
            }
        }
        for i in 0..n {
            mats.push(m.gamma()[(i, 0)]);
            mats.push(m.gamma()[(i, 1)]);
        }
        for r in 0..3 {
            for j in 0..n {
                mats.push(m.c()[(r, j)]);
            }
        }
        for r in 0..3 {
            mats.push(m.d()[(r, 0)]);
            mats.push(m.d()[(r, 1)]);
        }
    }
    fn new(spec: &PlantSpec) -> Self {
        let n = spec.nominal.n_states();
        let mut mats = Vec::with_capacity(2 * Self::block_len(n));
        Self::push_block(&mut mats, &spec.nominal);
        if let Some(f) = &spec.float {
            Self::push_block(&mut mats, f);
        }
        Flat {
            n,
            mats,
            has_float: spec.float.is_some(),
            x: vec![0.0; n],
            next: vec![0.0; n],
        }
    }
    fn block(&self, float: bool) -> &[f64] {
        let len = Self::block_len(self.n);
        let start = if float && self.has_float { len } else { 0 };
        &self.mats[start..start + len]
    }
    fn advance(&mut self, float: bool, u: [f64; 2]) {
        let n = self.n;
        let len = Self::block_len(n);
        let start = if float && self.has_float { len } else { 0 };
        let b = &self.mats[start..start + len];
        let (phi, rest) = b.split_at(n * n);
        let gamma = &rest[..2 * n];
        for i in 0..n {
            let mut acc = gamma[2 * i] * u[0] + gamma[2 * i + 1] * u[1];
            for (p, x) in phi[i * n..(i + 1) * n].iter().zip(&self.x) {
                acc += p * x;
            }
            self.next[i] = acc;
        }
        std::mem::swap(&mut self.x, &mut self.next);
    }
    fn output(&self, float: bool, u: [f64; 2]) -> [f64; 3] {
        let n = self.n;
        let b = self.block(float);
        let c = &b[n * n + 2 * n..n * n + 5 * n];
        let d = &b[n * n + 5 * n..];
        let mut y = [0.0; 3];
        for (r, yr) in y.iter_mut().enumerate() {
            let mut acc = d[2 * r] * u[0] + d[2 * r + 1] * u[1];
            for (cj, x) in c[r * n..(r + 1) * n].iter().zip(&self.x) {
                acc += cj * x;
            }
            *yr = acc;
        }
        y
    }
}

macro_rules! kernels {
    ($($v:ident = $n:literal),* $(,)?) => {
        // Boxed: each channel then holds only its own model's size (the
        // inline enum would be as large as the 12-state variant, ~3.5 KB),
        // which keeps a 64-channel rig's working set small.
        #[derive(Debug, Clone)]
        enum Kernel {
            $($v(Box<Fixed<$n>>),)*
            Flat(Flat),
        }

        impl Kernel {
            fn new(spec: &PlantSpec) -> Kernel {
                match spec.nominal.n_states() {
                    // 3 states run in the 4-state kernel, zero-padded: measured
                    // faster (bench/plant_step.rs: 3-wide columns vectorise
                    // as a pair plus a scalar, with a longer dependency chain).
                    3 => Kernel::N4(Box::new(Fixed::<4>::new(spec))),
                    $($n => Kernel::$v(Box::new(Fixed::<$n>::new(spec))),)*
                    _ => Kernel::Flat(Flat::new(spec)),
                }
            }
            #[inline]
            fn advance(&mut self, float: bool, u: [f64; 2]) {
                match self {
                    $(Kernel::$v(k) => k.advance(float, u),)*
                    Kernel::Flat(k) => k.advance(float, u),
                }
            }
            #[inline]
            fn step(&mut self, float: bool, u: [f64; 2]) -> [f64; 3] {
                match self {
                    $(Kernel::$v(k) => k.step(float, u),)*
                    Kernel::Flat(k) => {
                        k.advance(float, u);
                        k.output(float, u)
                    }
                }
            }
            #[inline]
            fn output(&self, float: bool, u: [f64; 2]) -> [f64; 3] {
                match self {
                    $(Kernel::$v(k) => k.mats(float).output(&k.x, u),)*
                    Kernel::Flat(k) => k.output(float, u),
                }
            }
            fn state(&self) -> &[f64] {
                match self {
                    $(Kernel::$v(k) => &k.x[..],)*
                    Kernel::Flat(k) => &k.x[..],
                }
            }
            fn state_mut(&mut self) -> &mut [f64] {
                match self {
                    $(Kernel::$v(k) => &mut k.x[..],)*
                    Kernel::Flat(k) => &mut k.x[..],
                }
            }
            fn is_fixed(&self) -> bool {
                !matches!(self, Kernel::Flat(_))
            }
        }
    };
}

kernels!(
    N4 = 4,
    N5 = 5,
    N6 = 6,
    N7 = 7,
    N8 = 8,
    N9 = 9,
    N10 = 10,
    N11 = 11,
    N12 = 12
);

/// One actuator model ready to step: its matrices in fixed-size storage and
/// its state vector `x` (starting at zero).
///
/// # Real-time
/// [`Plant::advance`], [`Plant::output`] and the state accessors are
/// allocation-free and lock-free, O(n²) in the number of states.
#[derive(Debug, Clone)]
pub struct Plant {
    kernel: Kernel,
    n: usize,
    delta_state: usize,
    delta_dot_state: usize,
    has_float: bool,
    dt_s: f64,
}

impl Plant {
    /// Checks `spec` (two inputs, ≥ 3 outputs, state indices in range, a float
    /// variant of the same size and `dt_s`) and copies its matrices into
    /// fixed-size storage.
    pub fn new(spec: &PlantSpec) -> Result<Plant, PlantError> {
        let nom = &spec.nominal;
        let n = nom.n_states();
        if n == 0 {
            return Err(PlantError::NoStates);
        }
        let dt = nom.dt_s();
        if !(dt.is_finite() && dt > 0.0) {
            return Err(PlantError::Dt(dt));
        }
        for (which, m) in [("nominal", Some(nom)), ("float", spec.float.as_ref())] {
            let Some(m) = m else { continue };
            if m.n_inputs() != 2 {
                return Err(PlantError::Inputs {
                    which,
                    got: m.n_inputs(),
                });
            }
            if m.n_outputs() < 3 {
                return Err(PlantError::Outputs {
                    which,
                    got: m.n_outputs(),
                });
            }
        }
        if let Some(f) = &spec.float {
            if f.n_states() != n {
                return Err(PlantError::FloatStates {
                    got: f.n_states(),
                    expected: n,
                });
            }
            if f.dt_s() != dt {
                return Err(PlantError::FloatDt {
                    got: f.dt_s(),
                    expected: dt,
                });
            }
        }
        for (field, got) in [
            ("delta_state", spec.delta_state),
            ("delta_dot_state", spec.delta_dot_state),
        ] {
            if got >= n {
                return Err(PlantError::StateIndex {
                    field,
                    got,
                    n_states: n,
                });
            }
        }
        if spec.delta_state == spec.delta_dot_state {
            return Err(PlantError::SameStateIndex(spec.delta_state));
        }
        Ok(Plant {
            kernel: Kernel::new(spec),
            n,
            delta_state: spec.delta_state,
            delta_dot_state: spec.delta_dot_state,
            has_float: spec.float.is_some(),
            dt_s: dt,
        })
    }

    /// `x ← Φx + Γu` with the nominal matrices, or the float variant's when
    /// `float` is true and one was given.
    #[inline]
    pub fn advance(&mut self, float: bool, u: [f64; 2]) {
        self.kernel.advance(float, u)
    }

    /// `x ← Φx + Γu`, then `y = Cx + Du` for the new state: one dispatch for
    /// both (the stepper's hot path).
    #[inline]
    pub fn step(&mut self, float: bool, u: [f64; 2]) -> [f64; 3] {
        self.kernel.step(float, u)
    }

    /// `y = Cx + Du` (the first three outputs: δ, δ̇, δ̈) for the current
    /// state and the input `u`.
    #[inline]
    pub fn output(&self, float: bool, u: [f64; 2]) -> [f64; 3] {
        self.kernel.output(float, u)
    }

    /// The state vector.
    pub fn state(&self) -> &[f64] {
        &self.kernel.state()[..self.n]
    }

    /// The state vector, writable (for stops, stuck, initial conditions).
    pub fn state_mut(&mut self) -> &mut [f64] {
        let n = self.n;
        &mut self.kernel.state_mut()[..n]
    }

    /// δ as held in the state vector.
    pub fn delta(&self) -> f64 {
        self.state()[self.delta_state]
    }

    /// δ̇ as held in the state vector.
    pub fn delta_dot(&self) -> f64 {
        self.state()[self.delta_dot_state]
    }

    /// Writes δ and δ̇ into the state vector.
    pub fn set_delta(&mut self, delta: f64, delta_dot: f64) {
        let (i, j) = (self.delta_state, self.delta_dot_state);
        let x = self.state_mut();
        x[i] = delta;
        x[j] = delta_dot;
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.n
    }

    /// True if a float variant was given.
    pub fn has_float(&self) -> bool {
        self.has_float
    }

    /// The sample time the model was discretized for, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// True if this plant uses a const-generic fixed-size kernel (3 to 12
    /// states; 3 runs zero-padded in the 4-state kernel) rather than flat
    /// storage.
    pub fn is_fixed_size(&self) -> bool {
        self.kernel.is_fixed()
    }

    /// The whole state the kernel steps: [`Plant::state`] and, for a
    /// 3-state plant in the 4-state kernel, the padding state (always 0).
    pub(crate) fn kernel_state(&self) -> &[f64] {
        self.kernel.state()
    }

    /// [`Plant::kernel_state`], writable.
    pub(crate) fn kernel_state_mut(&mut self) -> &mut [f64] {
        self.kernel.state_mut()
    }

    /// The size of the fixed-size kernel this plant runs (4 for 3 states),
    /// `None` for flat storage: plants of one kernel size can share a
    /// [`PlantBatch`].
    pub(crate) fn kernel_states(&self) -> Option<usize> {
        self.kernel.is_fixed().then(|| self.kernel.state().len())
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::testing::{random_model, servo_with_float as first_order_servo};

    #[test]
    fn fixed_and_flat_kernels_agree_bit_for_bit() {
        for n in 3..=12 {
            let spec = random_model(n, 1e-3, n as u64);
            let mut stepped = Plant::new(&spec).unwrap();
            let mut fixed = Plant::new(&spec).unwrap();
            assert!(fixed.is_fixed_size());
            let mut flat = Plant {
                kernel: Kernel::Flat(Flat::new(&spec)),
                ..fixed.clone()
            };
            for k in 0..200 {
                let u = [((k as f64) * 0.01).sin(), 0.3];
                fixed.advance(false, u);
                flat.advance(false, u);
                assert_eq!(fixed.state(), flat.state(), "n = {n}, k = {k}");
                assert_eq!(fixed.output(false, u), flat.output(false, u));
                assert_eq!(stepped.step(false, u), fixed.output(false, u));
            }
        }
    }

    #[test]
    fn step_matches_a_naive_matvec_of_the_discrete_matrices() {
        let spec = random_model(5, 1e-3, 9);
        let mut p = Plant::new(&spec).unwrap();
        let mut x = vec![0.0; 5];
        for k in 0..50 {
            let u = [0.1 * k as f64, -0.2];
            let next: Vec<f64> = (0..5)
                .map(|i| {
                    let mut acc = 0.0;
                    for j in 0..5 {
                        acc += spec.nominal.phi()[(i, j)] * x[j];
                    }
                    acc + spec.nominal.gamma()[(i, 0)] * u[0] + spec.nominal.gamma()[(i, 1)] * u[1]
                })
                .collect();
            x = next;
            p.advance(false, u);
            for i in 0..5 {
                assert!((p.state()[i] - x[i]).abs() <= 1e-12 * (1.0 + x[i].abs()));
            }
        }
    }

    #[test]
    fn first_order_servo_settles_at_the_command() {
        let spec = first_order_servo(1e-3, 50.0);
        let mut p = Plant::new(&spec).unwrap();
        for _ in 0..2000 {
            p.advance(false, [0.1, 0.0]);
        }
        assert!((p.delta() - 0.1).abs() < 1e-9, "δ = {}", p.delta());
    }

    #[test]
    fn bad_specs_are_refused_with_the_field_named() {
        let mut spec = first_order_servo(1e-3, 50.0);
        spec.delta_state = 7;
        let e = Plant::new(&spec).unwrap_err();
        assert_eq!(
            e,
            PlantError::StateIndex {
                field: "delta_state",
                got: 7,
                n_states: 3
            }
        );
        assert!(e.to_string().contains("delta_state"));
        let mut spec = first_order_servo(1e-3, 50.0);
        spec.delta_dot_state = spec.delta_state;
        assert!(matches!(
            Plant::new(&spec),
            Err(PlantError::SameStateIndex(_))
        ));
        let mut spec = first_order_servo(1e-3, 50.0);
        spec.float = Some(random_model(4, 1e-3, 1).nominal);
        assert!(matches!(
            Plant::new(&spec),
            Err(PlantError::FloatStates { .. })
        ));
    }
}
