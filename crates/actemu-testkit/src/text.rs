//! Parsing what the processes under test print.

/// The unsigned number right after the first `key` in `text`, e.g. `number_after(stderr,
/// "stopped by signal after ")`. Panics (showing `text`) if there is none.
pub fn number_after(text: &str, key: &str) -> u64 {
    text.split(key)
        .nth(1)
        .and_then(|s| s.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no number after {key:?} in\n{text}"))
}

/// The unsigned number just before the first `key` in `line` (after a space
/// or `(`), e.g. `number_before("3 refused (2 NaN)", "refused")` = 3. Panics
/// (showing `line`) if there is none.
pub fn number_before(line: &str, key: &str) -> u64 {
    let at = line
        .find(key)
        .unwrap_or_else(|| panic!("{key:?} in {line}"));
    line[..at]
        .trim_end()
        .rsplit([' ', '('])
        .next()
        .unwrap()
        .parse()
        .unwrap_or_else(|_| panic!("a number before {key:?} in {line}"))
}

/// The number of `"key": <number>` in a one-line JSON object such as the Python peers
/// print. Panics (showing `row`) if the key is missing or its value is not a number.
pub fn json_number(row: &str, key: &str) -> f64 {
    let k = format!("\"{key}\": ");
    let at = row.find(&k).unwrap_or_else(|| panic!("{key} in {row}")) + k.len();
    row[at..]
        .split([',', '}'])
        .next()
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("{key} is no number in {row}"))
}

/// The string of `"key": "<string>"` in a one-line JSON object such as the Python peers
/// print (no escapes inside). Panics (showing `row`) if the key is missing.
pub fn json_str<'a>(row: &'a str, key: &str) -> &'a str {
    let k = format!("\"{key}\": \"");
    let at = row.find(&k).unwrap_or_else(|| panic!("{key} in {row}")) + k.len();
    row[at..]
        .split('"')
        .next()
        .unwrap_or_else(|| panic!("{key} is no string in {row}"))
}

/// The bytes of a hex string (`"E80301"` → `[0xE8, 0x03, 0x01]`), as `candump` and the
/// test peers print CAN payloads. Panics on a non-hex digit; an odd last digit is ignored.
pub fn hex_bytes(hex: &str) -> Vec<u8> {
    (0..hex.len() / 2)
        .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).expect("hex byte"))
        .collect()
}

/// The `f64` whose bits are the hex number `s` (the peers print values as
/// `{:016x}` of `to_bits()`, so a comparison is bit for bit). Panics if `s` is not hex.
pub fn f64_from_hex_bits(s: &str) -> f64 {
    f64::from_bits(u64::from_str_radix(s, 16).expect("hex f64 bits"))
}

/// A per-tick CSV (`actemu sim`, `run --log x.csv`, `log csv`) as its header and rows of
/// cells, unquoted (actemu's CSVs quote nothing). Panics on empty text.
pub fn read_csv(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut lines = text.lines();
    let header = lines
        .next()
        .expect("a CSV header")
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    (header, rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn number_after_reads_the_digits_right_after_the_key() {
        let s = "actemu run: stopped by signal after 812 ticks (0 overruns)";
        assert_eq!(number_after(s, "after "), 812);
        assert_eq!(number_after(s, "("), 0);
    }

    #[test]
    #[should_panic(expected = "no number after")]
    fn number_after_panics_without_the_key() {
        number_after("nothing here", "after ");
    }

    #[test]
    fn json_number_reads_a_key_of_a_one_line_object() {
        let row = r#"{"sent": 42, "delta": -0.125}"#;
        assert_eq!(json_number(row, "sent"), 42.0);
        assert_eq!(json_number(row, "delta"), -0.125);
        assert_eq!(json_str(r#"{"raw": "E803", "n": 1}"#, "raw"), "E803");
    }

    #[test]
    fn hex_bytes_and_hex_bits_round_trip() {
        assert_eq!(hex_bytes("E80301"), [0xE8, 0x03, 0x01]);
        let x = -0.1f64;
        assert_eq!(
            f64_from_hex_bits(&format!("{:016x}", x.to_bits())).to_bits(),
            x.to_bits()
        );
    }

    #[test]
    fn read_csv_splits_header_and_rows() {
        let (h, rows) = read_csv("a,b\n1,\n,2\n");
        assert_eq!(h, ["a", "b"]);
        assert_eq!(rows, [vec!["1", ""], vec!["", "2"]]);
    }
}
