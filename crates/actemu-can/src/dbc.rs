//! DBC export of a rig's protocol ([`dbc`]).

use crate::config::{ByteOrder, CanConfig, CanMode};
use crate::wire::{FD_ACTUATORS_PER_FRAME, LOAD_LEN, STATE_RECORD_LEN, command_len, fd_len};
use std::fmt::Write as _;

/// A name as a DBC identifier: `[A-Za-z0-9_]`, starting with a letter
/// (other characters become `_`; a leading digit gets an `A` prefix).
pub fn dbc_name(name: &str) -> String {
    let mut s: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if !s.starts_with(|c: char| c.is_ascii_alphabetic()) {
        s.insert(0, 'A');
    }
    s
}

fn num(x: f64) -> String {
    // Enough digits for any LSB, without binary noise (3.2767000000000004).
    let s = format!("{:.9}", x);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

struct Sig<'a> {
    name: String,
    byte: usize,
    lo_bit: usize,
    len: usize,
    signed: bool,
    factor: f64,
    range: (f64, f64),
    unit: &'a str,
}

fn write_sig(out: &mut String, order: ByteOrder, s: &Sig<'_>, receiver: &str) {
    // Intel: start = LSB position. Motorola: start = MSB position in DBC's
    // bit numbering (byte·8 + bit, MSB of a 16-bit signal in the first byte).
    let (start, o) = match order {
        ByteOrder::Little => (s.byte * 8 + s.lo_bit, 1),
        ByteOrder::Big if s.len == 16 => (s.byte * 8 + 7, 0),
        ByteOrder::Big => (s.byte * 8 + s.lo_bit + s.len - 1, 0),
    };
    let _ = writeln!(
        out,
        " SG_ {} : {}|{}@{}{} ({},0) [{}|{}] \"{}\" {}",
        s.name,
        start,
        s.len,
        o,
        if s.signed { '-' } else { '+' },
        num(s.factor),
        num(s.range.0),
        num(s.range.1),
        s.unit,
        receiver
    );
}

fn i16_sig<'a>(name: String, byte: usize, lsb: f64, unit: &'a str) -> Sig<'a> {
    Sig {
        name,
        byte,
        lo_bit: 0,
        len: 16,
        signed: true,
        factor: lsb,
        range: (-32767.0 * lsb, 32767.0 * lsb),
        unit,
    }
}

fn bits_sig(name: String, byte: usize, lo_bit: usize, len: usize) -> Sig<'static> {
    Sig {
        name,
        byte,
        lo_bit,
        len,
        signed: false,
        factor: 1.0,
        range: (0.0, ((1u32 << len) - 1) as f64),
        unit: "",
    }
}

fn wire_id(cfg: &CanConfig, id: u32) -> u32 {
    // DBC marks 29-bit identifiers with bit 31.
    if cfg.extended() { id | 0x8000_0000 } else { id }
}

fn cycle_ms(hz: f64) -> u32 {
    // GenMsgCycleTime is an integer in ms; rates above 1 kHz show as 1.
    ((1000.0 / hz).round() as u32).max(1)
}

/// The rig's protocol as a DBC file: per actuator (names in config order,
/// made DBC identifiers by [`dbc_name`]) a `<NAME>_CMD`, `<NAME>_LOAD` and
/// (classic) `<NAME>_STATE` message, or (FD) `STATE_<j>` messages of up to 8
/// actuators; signal factors, ranges and units from the scaling;
/// `GenMsgCycleTime` from `rate_hz` (commands) and the decimation (states);
/// `VAL_` tables for the mode byte and the flags; FD messages carry
/// `VFrameFormat` `StandardCAN_FD`/`ExtendedCAN_FD` and `CANFD_BRS`.
/// Nodes: `ACTEMU` (the emulator) and `FC` (the flight computer / peer).
pub fn dbc(cfg: &CanConfig, names: &[String], rate_hz: f64) -> String {
    let o = cfg.byte_order;
    let s = &cfg.scaling;
    let names: Vec<String> = names.iter().map(|n| dbc_name(n)).collect();
    let fd = cfg.mode == CanMode::Fd;
    let cmd_hz = cfg.command_rate_hz.unwrap_or(rate_hz);
    let state_hz = rate_hz / cfg.state_every_n_ticks.max(1) as f64;
    let cbits = cfg.counter_bits as usize;
    let mut out = String::new();
    out.push_str("VERSION \"actemu\"\n\nNS_ :\n\tCM_\n\tBA_DEF_\n\tBA_\n\tVAL_\n\tBA_DEF_DEF_\n\nBS_:\n\nBU_: ACTEMU FC\n\n");
    let mut cycles: Vec<(u32, u32)> = Vec::new();
    let mut vals = String::new();
    let mut cms = String::new();
    // The receive rules of `RxDecoder` / `CounterTracker`, for whoever
    // reads only the DBC.
    let counter_rule = format!(
        "Rolling counter: steps by 1 per frame; a jump forward of up to {} is accepted and the frames skipped are counted lost; a repeat or a step back is rejected, and a second step back in sequence with the first resynchronises.",
        (1u32 << cbits) / 2
    );
    let hold = if cfg.mode_byte {
        " Mode HOLD keeps the last command as a fresh one (it refreshes the command timeout)."
    } else {
        ""
    };
    let format = if fd {
        ""
    } else {
        " Classic CAN only: a CAN FD frame is rejected."
    };
    for (i, name) in names.iter().enumerate() {
        let id = wire_id(cfg, cfg.command_base_id + i as u32);
        let _ = writeln!(out, "BO_ {} {}_CMD: {} FC", id, name, command_len(cfg));
        write_sig(
            &mut out,
            o,
            &i16_sig(format!("{name}_delta_cmd"), 0, s.cmd_rad_per_lsb, "rad"),
            "ACTEMU",
        );
        write_sig(
            &mut out,
            o,
            &bits_sig(format!("{name}_cmd_counter"), 2, 0, cbits),
            "ACTEMU",
        );
        if cfg.mode_byte {
            write_sig(
                &mut out,
                o,
                &bits_sig(format!("{name}_mode"), 3, 0, 8),
                "ACTEMU",
            );
            let _ = writeln!(vals, "VAL_ {id} {name}_mode 0 \"ACTIVE\" 1 \"HOLD\" ;");
        }
        out.push('\n');
        cycles.push((id, cycle_ms(cmd_hz)));
        let _ = writeln!(
            cms,
            "CM_ BO_ {id} \"Command of actuator {i}. {counter_rule}{hold}{format}\";"
        );
        let id = wire_id(cfg, cfg.load_base_id + i as u32);
        let _ = writeln!(
            cms,
            "CM_ BO_ {id} \"Load torque of actuator {i}. {counter_rule}{format}\";"
        );
        let _ = writeln!(out, "BO_ {} {}_LOAD: {} FC", id, name, LOAD_LEN);
        write_sig(
            &mut out,
            o,
            &i16_sig(
                format!("{name}_load_torque"),
                0,
                s.load_per_lsb,
                &cfg.load_unit,
            ),
            "ACTEMU",
        );
        write_sig(
            &mut out,
            o,
            &bits_sig(format!("{name}_load_counter"), 2, 0, cbits),
            "ACTEMU",
        );
        out.push('\n');
        cycles.push((id, cycle_ms(cmd_hz)));
    }
    let state_record = |out: &mut String, vals: &mut String, id: u32, name: &str, base: usize| {
        write_sig(
            out,
            o,
            &i16_sig(format!("{name}_delta"), base, s.delta_rad_per_lsb, "rad"),
            "FC",
        );
        write_sig(
            out,
            o,
            &i16_sig(
                format!("{name}_delta_dot"),
                base + 2,
                s.delta_dot_rad_s_per_lsb,
                "rad/s",
            ),
            "FC",
        );
        write_sig(
            out,
            o,
            &i16_sig(
                format!("{name}_delta_ddot"),
                base + 4,
                s.delta_ddot_rad_s2_per_lsb,
                "rad/s^2",
            ),
            "FC",
        );
        for (bit, flag) in ["saturated", "stale", "failure", "rejected"]
            .iter()
            .enumerate()
        {
            write_sig(
                out,
                o,
                &bits_sig(format!("{name}_{flag}"), base + 6, bit, 1),
                "FC",
            );
            let _ = writeln!(
                vals,
                "VAL_ {id} {name}_{flag} 0 \"OK\" 1 \"{}\" ;",
                flag.to_uppercase()
            );
        }
        write_sig(
            out,
            o,
            &bits_sig(format!("{name}_state_counter"), base + 6, 4, 4),
            "FC",
        );
        write_sig(
            out,
            o,
            &bits_sig(format!("{name}_cmd_echo"), base + 7, 0, 8),
            "FC",
        );
    };
    let mut fd_ids = Vec::new();
    if fd {
        for (j, chunk) in names.chunks(FD_ACTUATORS_PER_FRAME).enumerate() {
            let id = wire_id(cfg, cfg.state_base_id + j as u32);
            let len = fd_len(chunk.len() * STATE_RECORD_LEN).unwrap_or(64);
            let _ = writeln!(out, "BO_ {id} STATE_{j}: {len} ACTEMU");
            for (k, name) in chunk.iter().enumerate() {
                state_record(&mut out, &mut vals, id, name, k * STATE_RECORD_LEN);
            }
            out.push('\n');
            cycles.push((id, cycle_ms(state_hz)));
            fd_ids.push(id);
        }
    } else {
        for (i, name) in names.iter().enumerate() {
            let id = wire_id(cfg, cfg.state_base_id + i as u32);
            let _ = writeln!(out, "BO_ {id} {name}_STATE: {STATE_RECORD_LEN} ACTEMU");
            state_record(&mut out, &mut vals, id, name, 0);
            out.push('\n');
            cycles.push((id, cycle_ms(state_hz)));
        }
    }
    out.push_str(&cms);
    out.push_str("BA_DEF_ BO_ \"GenMsgCycleTime\" INT 0 65535;\n");
    out.push_str("BA_DEF_ \"BusType\" STRING ;\n");
    if fd {
        out.push_str("BA_DEF_ BO_ \"VFrameFormat\" ENUM \"StandardCAN\",\"ExtendedCAN\",\"reserved\",\"J1939PG\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"StandardCAN_FD\",\"ExtendedCAN_FD\";\n");
        out.push_str("BA_DEF_ BO_ \"CANFD_BRS\" ENUM \"0\",\"1\";\n");
    }
    out.push_str("BA_DEF_DEF_ \"GenMsgCycleTime\" 0;\n");
    out.push_str("BA_DEF_DEF_ \"BusType\" \"CAN\";\n");
    if fd {
        out.push_str("BA_DEF_DEF_ \"VFrameFormat\" \"StandardCAN\";\n");
        out.push_str("BA_DEF_DEF_ \"CANFD_BRS\" \"1\";\n");
    }
    let _ = writeln!(
        out,
        "BA_ \"BusType\" \"{}\";",
        if fd { "CAN FD" } else { "CAN" }
    );
    for (id, ms) in &cycles {
        let _ = writeln!(out, "BA_ \"GenMsgCycleTime\" BO_ {id} {ms};");
    }
    if fd {
        let format = if cfg.extended() { 15 } else { 14 };
        for (id, _) in &cycles {
            let _ = writeln!(out, "BA_ \"VFrameFormat\" BO_ {id} {format};");
            let _ = writeln!(out, "BA_ \"CANFD_BRS\" BO_ {id} {};", u8::from(cfg.brs));
        }
    }
    out.push_str(&vals);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_become_dbc_identifiers() {
        assert_eq!(dbc_name("left-elevon"), "left_elevon");
        assert_eq!(dbc_name("2nd"), "A2nd");
    }

    #[test]
    fn a_classic_rig_has_three_messages_per_actuator_with_scaling() {
        let cfg = CanConfig::default();
        let d = dbc(&cfg, &["ail".into(), "rud".into()], 1000.0);
        assert_eq!(d.lines().filter(|l| l.starts_with("BO_ ")).count(), 6);
        assert!(d.contains("BO_ 256 ail_CMD: 3 FC"), "{d}");
        assert!(
            d.contains(" SG_ ail_delta_cmd : 0|16@1- (0.0001,0) [-3.2767|3.2767] \"rad\" ACTEMU"),
            "{d}"
        );
        assert!(
            d.contains(" SG_ rud_delta_ddot : 32|16@1- (0.1,0) [-3276.7|3276.7] \"rad/s^2\" FC"),
            "{d}"
        );
        assert!(
            d.contains(" SG_ rud_state_counter : 52|4@1+ (1,0) [0|15] \"\" FC"),
            "{d}"
        );
        assert!(d.contains("BA_ \"GenMsgCycleTime\" BO_ 769 1;"), "{d}");
        assert!(
            d.contains("VAL_ 769 rud_rejected 0 \"OK\" 1 \"REJECTED\" ;"),
            "{d}"
        );
    }

    // Issue 11: the counter resynchronisation is part of the frame table,
    // and the DBC says it too.
    #[test]
    fn the_comments_state_the_receive_rules() {
        let cfg = CanConfig {
            mode_byte: true,
            ..Default::default()
        };
        let d = dbc(&cfg, &["ail".into()], 1000.0);
        let cm = |id: u32| {
            d.lines()
                .find(|l| l.starts_with(&format!("CM_ BO_ {id} ")))
                .unwrap_or_else(|| panic!("no comment for {id} in {d}"))
        };
        for id in [256, 512] {
            let c = cm(id);
            assert!(
                c.contains(
                    "a jump forward of up to 8 is accepted and the frames skipped are counted lost"
                ) && c.contains("a repeat or a step back is rejected")
                    && c.contains("a CAN FD frame is rejected"),
                "{c}"
            );
        }
        assert!(cm(256).contains("Mode HOLD keeps the last command"));
        assert!(!cm(512).contains("HOLD"));
        let fd = CanConfig {
            mode: CanMode::Fd,
            counter_bits: 8,
            ..Default::default()
        };
        let d = dbc(&fd, &["ail".into()], 1000.0);
        assert!(d.contains("a jump forward of up to 128"), "{d}");
        assert!(!d.contains("Classic CAN only"), "{d}");
    }

    #[test]
    fn big_endian_signals_start_at_their_msb() {
        let cfg = CanConfig {
            byte_order: ByteOrder::Big,
            ..Default::default()
        };
        let d = dbc(&cfg, &["a".into()], 500.0);
        assert!(d.contains(" SG_ a_delta_dot : 23|16@0-"), "{d}");
        assert!(d.contains(" SG_ a_state_counter : 55|4@0+"), "{d}");
        assert!(d.contains(" SG_ a_stale : 49|1@0+"), "{d}");
        assert!(d.contains("BA_ \"GenMsgCycleTime\" BO_ 256 2;"), "{d}");
    }

    #[test]
    fn fd_rigs_pack_eight_states_per_message_and_mark_fd() {
        let cfg = CanConfig {
            mode: CanMode::Fd,
            id_format: crate::config::IdFormat::Extended,
            ..Default::default()
        };
        let names: Vec<String> = (0..9).map(|i| format!("s{i}")).collect();
        let d = dbc(&cfg, &names, 1000.0);
        assert!(
            d.contains(&format!(
                "BO_ {} STATE_0: 64 ACTEMU",
                0x300u32 | 0x8000_0000
            )),
            "{d}"
        );
        assert!(
            d.contains(&format!("BO_ {} STATE_1: 8 ACTEMU", 0x301u32 | 0x8000_0000)),
            "{d}"
        );
        assert!(d.contains(" SG_ s7_cmd_echo : 504|8@1+"), "{d}");
        assert!(d.contains(&format!(
            "BA_ \"VFrameFormat\" BO_ {} 15;",
            0x300u32 | 0x8000_0000
        )));
    }
}
