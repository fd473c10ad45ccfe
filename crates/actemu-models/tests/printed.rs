//! The three systems the manual prints (§4.4 Shuttle Elevon without filter,
//! §4.7 TVC example and EMA rudder), entry by entry, to the printed digits,
//! in the printed state order.

mod common;
use common::{assert_matrix, model};

const Z: Option<&str> = Some("0.000000000000E+00");
const ONE: Option<&str> = Some("0.100000000000E+01");

fn p(s: &'static str) -> Option<&'static str> {
    Some(s)
}

#[test]
fn tvc_engine_actuator_example_matches_printed_system() {
    let m = model("TVC Engine Actuator Example ...");
    assert_eq!(
        (m.ss.n_states(), m.ss.n_inputs(), m.ss.n_outputs()),
        (3, 2, 3)
    );
    let r3 = [
        p("0.925431571454E+05"),
        p("-0.277629471436E+05"),
        p("-0.211865354791E+01"),
    ];
    assert_matrix(
        "A",
        m.ss.a(),
        &[
            // The scan dropped a digit of A(1,2): checked to the 11 printed.
            &[p("-0.241076622222E+02"), p("-0.77886293333E+01"), Z],
            &[Z, Z, ONE],
            &r3,
        ],
    );
    assert_matrix(
        "B",
        m.ss.b(),
        &[
            &[p("0.146803800000E+02"), Z],
            &[Z, Z],
            &[Z, p("0.254239442707E+00")],
        ],
    );
    assert_matrix("C", m.ss.c(), &[&[Z, ONE, Z], &[Z, Z, ONE], &r3]);
    assert_matrix(
        "D",
        m.ss.d(),
        &[&[Z, Z], &[Z, Z], &[Z, p("0.254239442707E+00")]],
    );
    assert_eq!(
        m.ss.state_names()[0],
        "Actuator Piston Position (Xp) (feet)"
    );
    assert_eq!(m.ss.state_names()[1], "Load Rotation, (Delta) (radians)");
    assert_eq!(m.ss.state_names()[2], "Load Rate, (Delta-dot) (rad/sec)");
}

#[test]
fn shuttle_elevon_without_filter_matches_printed_system() {
    let m = model("Shuttle Elevon Actuator (without filter)");
    assert_eq!(
        (m.ss.n_states(), m.ss.n_inputs(), m.ss.n_outputs()),
        (4, 2, 3)
    );
    assert_matrix(
        "A",
        m.ss.a(),
        &[
            &[
                p("-0.476444909333E+02"),
                p("-0.847340446418E+04"),
                p("-0.167404640751E+04"),
                p("-0.300977352000E+03"),
            ],
            // The scan added a digit to A(2,1): checked to the 13 printed.
            &[
                p("-0.9438000000000E-01"),
                p("-0.203433315667E+02"),
                p("-0.401912611041E+01"),
                Z,
            ],
            &[Z, Z, Z, ONE],
            &[Z],
        ],
    );
    assert_matrix(
        "B",
        m.ss.b(),
        &[
            &[p("0.779654257565E+04"), Z],
            &[p("0.187182910200E+02"), Z],
            &[Z, Z],
            &[Z, p("0.372203818811E-02")],
        ],
    );
    assert_matrix(
        "C",
        m.ss.c(),
        &[&[Z, Z], &[Z, Z], &[Z, p("0.430865076116E+04")]],
    );
    assert_matrix(
        "D",
        m.ss.d(),
        &[&[Z, Z], &[Z, Z], &[Z, p("0.372203818811E-02")]],
    );
}

#[test]
fn ema_rudder_type_b_feet_matches_printed_system() {
    let m = model("Electro-Mechanical Rudder Actuator, Type-B (feet)");
    assert_eq!(
        (m.ss.n_states(), m.ss.n_inputs(), m.ss.n_outputs()),
        (8, 2, 3)
    );
    let r4 = [
        p("0.141263958768E+03"),
        Z,
        p("-0.159921462756E+05"),
        p("-0.306513409962E+02"),
        Z,
        Z,
    ];
    assert_matrix(
        "A",
        m.ss.a(),
        &[
            &[Z, ONE, Z, Z, Z, Z],
            &[
                p("-0.205278194611E+07"),
                p("-0.285714285714E+00"),
                p("0.210685104220E+07"),
                Z,
                p("0.119657142857E+06"),
                Z,
            ],
            &[Z, Z, Z, ONE, Z, Z],
            &r4,
            &[Z, Z, Z, Z, Z, ONE],
            &[
                p("0.753833969328E+06"),
                Z,
                Z,
                Z,
                p("-0.443431746664E+05"),
                p("-0.300000000000E+04"),
            ],
            &[
                p("-0.171690899847E-01"),
                Z,
                p("-0.165632943569E+01"),
                Z,
                Z,
                Z,
            ],
            &[
                p("-0.686763599390E+02"),
                Z,
                p("-0.662531774276E+04"),
                Z,
                Z,
                Z,
            ],
        ],
    );
    assert_matrix(
        "B",
        m.ss.b(),
        &[
            &[Z, Z],
            &[Z, Z],
            &[Z, Z],
            &[Z, p("0.191570881226E-01")],
            &[Z, Z],
            &[None, None], // row 6 is lost in the scan
            &[p("0.360000000000E+01"), Z],
            &[p("0.144000000000E+05"), Z],
        ],
    );
    assert_matrix(
        "C",
        m.ss.c(),
        &[&[Z, Z, ONE, Z, Z, Z], &[Z, Z, Z, ONE, Z, Z], &r4],
    );
    assert_matrix(
        "D",
        m.ss.d(),
        &[&[Z, Z], &[Z, Z], &[Z, p("0.191570881226E-01")]],
    );
    let names = m.ss.state_names();
    assert_eq!(names[0], "Screw Gear Rotation Angle (theta), (rad)");
    assert_eq!(names[6], "Position Error Integral, (ft-sec)");
    assert_eq!(names[7], "First Order Compensator State");
}

#[test]
fn printed_systems_written_as_qdr_show_the_printed_numbers() {
    use actemu_models::QdrSystem;
    let m = model("Shuttle Elevon Actuator (without filter)");
    let text = QdrSystem::continuous(m.title(), &m.data.comments, &m.ss).to_qdr();
    assert!(text.contains(
        "Number of Inputs, States, Outputs, Sample Time dT (for discrete)=    2    4    3    0.0000"
    ), "{text}");
    assert!(
        text.contains(
            "1-Row  -0.476444909333E+02 -0.847340446418E+04 -0.167404640751E+04 -0.300977352000E+03"
        ),
        "{text}"
    );
    assert!(
        text.contains("4-Row   0.000000000000E+00  0.372203818811E-02"),
        "{text}"
    );
}
