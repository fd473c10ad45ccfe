//! The rules for rig and actuator names, said once: every transport, the
//! rig loader, the lock file and the log use these.

/// Most channels (actuators) one rig may have. Sizes read from files are
/// bounded by it before anything is allocated; a transport whose wire
/// format holds fewer says so when the rig is loaded (the iceoryx2 payload
/// holds 64).
pub const MAX_CHANNELS: usize = 256;

/// The rig-name rule, as error messages state it.
pub const RIG_NAME_RULE: &str = "1 to 64 characters of A-Z a-z 0-9 _ - . , not starting with . or a digit, and no two of _ - . in a row (the name with - and . made _ is the ROS 2 topic prefix)";

/// True if `name` can name a rig ([`RIG_NAME_RULE`]): 1 to 64 characters
/// of `A-Z a-z 0-9 _ - .`, not starting with `.` or a digit, and no two of
/// `_ - .` in a row. Such a name is safe in an iceoryx2 service name, a file
/// name (the lock, the log) and, through [`ros_token`], a valid ROS 2 name
/// token (no leading digit, no repeated `_`).
pub fn is_valid_rig_name(name: &str) -> bool {
    let sep = |b: u8| matches!(b, b'_' | b'-' | b'.');
    !name.is_empty()
        && name.len() <= 64
        && !name.starts_with('.')
        && !name.as_bytes()[0].is_ascii_digit()
        && name.bytes().all(|b| b.is_ascii_alphanumeric() || sep(b))
        && !name.as_bytes().windows(2).any(|w| sep(w[0]) && sep(w[1]))
}

/// The ROS 2 name token of a rig: its name with `-` and `.` made `_`
/// (`shuttle-2.a` → `shuttle_2_a`). For a name [`is_valid_rig_name`]
/// accepts, this is a valid ROS 2 token.
pub fn ros_token(rig: &str) -> String {
    rig.chars()
        .map(|c| if c == '-' || c == '.' { '_' } else { c })
        .collect()
}

/// The ROS 2 namespace of a rig's topics, `/<ros_token(rig)>`: the MCAP
/// log's topic prefix (`/<rig>/joint_states`, …) and the one function any
/// port that derives ROS 2 names from the rig name uses.
pub fn ros_namespace(rig: &str) -> String {
    format!("/{}", ros_token(rig))
}

/// True if `name` can name an actuator: 1 to 64 characters of
/// `A-Z a-z 0-9 _` (CSV column prefixes `<name>.cmd`, ROS 2 joint and topic
/// parts, CAN signal names).
pub fn is_valid_actuator_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 64
        && name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_')
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rig_names_are_service_and_file_safe() {
        assert!(is_valid_rig_name("shuttle_elevons-2.a"));
        for bad in ["", ".hidden", "a/b", "a b", &"x".repeat(65)] {
            assert!(!is_valid_rig_name(bad), "{bad:?}");
        }
    }

    /// A name the rule accepts maps to a valid ROS 2 token (no leading
    /// digit, only `[A-Za-z0-9_]`, no repeated `_`); the names that cannot
    /// are refused.
    #[test]
    fn rig_names_make_valid_ros_names() {
        for bad in ["9.rig-x", "0rig", "a-_b", "a..b", "a__b", "a.-b"] {
            assert!(!is_valid_rig_name(bad), "{bad:?}");
        }
        assert_eq!(ros_namespace("shuttle-2.a"), "/shuttle_2_a");
        // Every accepted name of up to 3 characters from a small alphabet.
        let alphabet = ["a", "Z", "7", "_", "-", "."];
        let mut names = vec![String::new()];
        for _ in 0..3 {
            names = names
                .iter()
                .flat_map(|p| alphabet.iter().map(move |c| format!("{p}{c}")))
                .collect();
            for n in names.iter().filter(|n| is_valid_rig_name(n)) {
                let t = ros_token(n);
                assert!(!t.as_bytes()[0].is_ascii_digit(), "{n:?} → {t:?}");
                assert!(!t.contains("__"), "{n:?} → {t:?}");
                assert!(t.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_'));
            }
        }
    }

    #[test]
    fn actuator_names_are_identifier_like() {
        assert!(is_valid_actuator_name("left_elevon_2"));
        for bad in ["", "a-b", "a.b", "ä", &"x".repeat(65)] {
            assert!(!is_valid_actuator_name(bad), "{bad:?}");
        }
    }
}
