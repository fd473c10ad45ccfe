use nalgebra::DMatrix;

/// Why a [`StateSpace`] could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum StateSpaceError {
    /// The matrices do not have compatible sizes.
    #[error("matrix {matrix} is {rows}x{cols}, expected {expected_rows}x{expected_cols}")]
    Dimension {
        /// Which matrix (`"A"`, `"B"`, `"C"`, `"D"`).
        matrix: &'static str,
        /// Rows found.
        rows: usize,
        /// Columns found.
        cols: usize,
        /// Rows expected.
        expected_rows: usize,
        /// Columns expected.
        expected_cols: usize,
    },
    /// An entry is NaN or infinite.
    #[error("matrix {matrix} entry ({row}, {col}) is not finite ({value})")]
    NonFinite {
        /// Which matrix.
        matrix: &'static str,
        /// 0-based row.
        row: usize,
        /// 0-based column.
        col: usize,
        /// The offending value.
        value: f64,
    },
    /// A name list does not match the number of states, inputs or outputs.
    #[error("{what} has {got} names, expected {expected}")]
    Names {
        /// `"states"`, `"inputs"` or `"outputs"`.
        what: &'static str,
        /// Names given.
        got: usize,
        /// Names expected.
        expected: usize,
    },
}

/// A continuous-time linear system `ẋ = Ax + Bu`, `y = Cx + Du` with a
/// name (a description, as in a Flixan `.Qdr` file) for every state, input
/// and output.
///
/// The sizes are checked once at construction: `A` is n×n, `B` n×m, `C` p×n,
/// `D` p×m, and every entry is finite.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    c: DMatrix<f64>,
    d: DMatrix<f64>,
    states: Vec<String>,
    inputs: Vec<String>,
    outputs: Vec<String>,
}

fn check_finite(matrix: &'static str, m: &DMatrix<f64>) -> Result<(), StateSpaceError> {
    for col in 0..m.ncols() {
        for row in 0..m.nrows() {
            let value = m[(row, col)];
            if !value.is_finite() {
                return Err(StateSpaceError::NonFinite {
                    matrix,
                    row,
                    col,
                    value,
                });
            }
        }
    }
    Ok(())
}

fn check_dim(
    matrix: &'static str,
    m: &DMatrix<f64>,
    expected_rows: usize,
    expected_cols: usize,
) -> Result<(), StateSpaceError> {
    if m.nrows() != expected_rows || m.ncols() != expected_cols {
        return Err(StateSpaceError::Dimension {
            matrix,
            rows: m.nrows(),
            cols: m.ncols(),
            expected_rows,
            expected_cols,
        });
    }
    Ok(())
}

fn default_names(prefix: &str, n: usize) -> Vec<String> {
    (1..=n).map(|i| format!("{prefix}{i}")).collect()
}

impl StateSpace {
    /// Builds a system from its four matrices; states, inputs and outputs are
    /// named `x1.., u1.., y1..` until [`StateSpace::with_names`] renames them.
    pub fn new(
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        c: DMatrix<f64>,
        d: DMatrix<f64>,
    ) -> Result<Self, StateSpaceError> {
        let n = a.nrows();
        let m = b.ncols();
        let p = c.nrows();
        check_dim("A", &a, n, n)?;
        check_dim("B", &b, n, m)?;
        check_dim("C", &c, p, n)?;
        check_dim("D", &d, p, m)?;
        for (name, mat) in [("A", &a), ("B", &b), ("C", &c), ("D", &d)] {
            check_finite(name, mat)?;
        }
        Ok(StateSpace {
            states: default_names("x", n),
            inputs: default_names("u", m),
            outputs: default_names("y", p),
            a,
            b,
            c,
            d,
        })
    }

    /// Replaces the names of the states, inputs and outputs.
    pub fn with_names(
        mut self,
        states: Vec<String>,
        inputs: Vec<String>,
        outputs: Vec<String>,
    ) -> Result<Self, StateSpaceError> {
        for (what, names, expected) in [
            ("states", &states, self.n_states()),
            ("inputs", &inputs, self.n_inputs()),
            ("outputs", &outputs, self.n_outputs()),
        ] {
            if names.len() != expected {
                return Err(StateSpaceError::Names {
                    what,
                    got: names.len(),
                    expected,
                });
            }
        }
        self.states = states;
        self.inputs = inputs;
        self.outputs = outputs;
        Ok(self)
    }

    /// The state matrix `A` (n×n).
    pub fn a(&self) -> &DMatrix<f64> {
        &self.a
    }
    /// The input matrix `B` (n×m).
    pub fn b(&self) -> &DMatrix<f64> {
        &self.b
    }
    /// The output matrix `C` (p×n).
    pub fn c(&self) -> &DMatrix<f64> {
        &self.c
    }
    /// The feed-through matrix `D` (p×m).
    pub fn d(&self) -> &DMatrix<f64> {
        &self.d
    }
    /// Number of states n.
    pub fn n_states(&self) -> usize {
        self.a.nrows()
    }
    /// Number of inputs m.
    pub fn n_inputs(&self) -> usize {
        self.b.ncols()
    }
    /// Number of outputs p.
    pub fn n_outputs(&self) -> usize {
        self.c.nrows()
    }
    /// State names, in state order.
    pub fn state_names(&self) -> &[String] {
        &self.states
    }
    /// Input names, in input order.
    pub fn input_names(&self) -> &[String] {
        &self.inputs
    }
    /// Output names, in output order.
    pub fn output_names(&self) -> &[String] {
        &self.outputs
    }
}

/// A discrete-time system `x[k+1] = Φx[k] + Γu[k]`, `y[k] = Cx[k] + Du[k]`
/// with the sample time it was made for and the names of its continuous
/// origin.
#[derive(Debug, Clone, PartialEq)]
pub struct Discrete {
    pub(crate) phi: DMatrix<f64>,
    pub(crate) gamma: DMatrix<f64>,
    pub(crate) c: DMatrix<f64>,
    pub(crate) d: DMatrix<f64>,
    pub(crate) dt_s: f64,
    pub(crate) states: Vec<String>,
    pub(crate) inputs: Vec<String>,
    pub(crate) outputs: Vec<String>,
}

impl Discrete {
    /// Builds a discrete system from given matrices (for example ones read
    /// back from a recorded log). Sizes and finiteness are checked as for
    /// [`StateSpace::new`]; `dt_s` is not checked here.
    pub fn from_parts(
        phi: DMatrix<f64>,
        gamma: DMatrix<f64>,
        c: DMatrix<f64>,
        d: DMatrix<f64>,
        dt_s: f64,
    ) -> Result<Self, StateSpaceError> {
        let ss = StateSpace::new(phi, gamma, c, d)?;
        Ok(Discrete {
            phi: ss.a,
            gamma: ss.b,
            c: ss.c,
            d: ss.d,
            dt_s,
            states: ss.states,
            inputs: ss.inputs,
            outputs: ss.outputs,
        })
    }

    /// The state transition matrix `Φ = e^{A·dt}` (n×n).
    pub fn phi(&self) -> &DMatrix<f64> {
        &self.phi
    }
    /// The input matrix `Γ = ∫₀^dt e^{Aτ} dτ · B` (n×m).
    pub fn gamma(&self) -> &DMatrix<f64> {
        &self.gamma
    }
    /// The output matrix `C` (p×n), as in the continuous system.
    pub fn c(&self) -> &DMatrix<f64> {
        &self.c
    }
    /// The feed-through matrix `D` (p×m), as in the continuous system.
    pub fn d(&self) -> &DMatrix<f64> {
        &self.d
    }
    /// The sample time in seconds.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }
    /// Number of states n.
    pub fn n_states(&self) -> usize {
        self.phi.nrows()
    }
    /// Number of inputs m.
    pub fn n_inputs(&self) -> usize {
        self.gamma.ncols()
    }
    /// Number of outputs p.
    pub fn n_outputs(&self) -> usize {
        self.c.nrows()
    }
    /// State names, in state order.
    pub fn state_names(&self) -> &[String] {
        &self.states
    }
    /// Input names.
    pub fn input_names(&self) -> &[String] {
        &self.inputs
    }
    /// Output names.
    pub fn output_names(&self) -> &[String] {
        &self.outputs
    }
}
