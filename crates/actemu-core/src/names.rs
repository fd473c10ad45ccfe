//! The rules for rig and actuator names, said once: every transport, the
//! rig loader, the lock file and the log use these.

/// Most channels (actuators) one rig may have. Sizes read from files are
/// bounded by it before anything is allocated; a transport whose wire
/// format holds fewer says so when the rig is loaded (the iceoryx2 payload
/// holds 64).
pub const MAX_CHANNELS: usize = 256;

/// True if `name` can name a rig: 1 to 64 characters of `A-Z a-z 0-9 _ - .`,
/// not starting with `.`: safe in an iceoryx2 service name, a file name
/// (the lock, the log) and, with `-` and `.` made `_`, a ROS 2 name.
pub fn is_valid_rig_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 64
        && !name.starts_with('.')
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.'))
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

    #[test]
    fn actuator_names_are_identifier_like() {
        assert!(is_valid_actuator_name("left_elevon_2"));
        for bad in ["", "a-b", "a.b", "ä", &"x".repeat(65)] {
            assert!(!is_valid_actuator_name(bad), "{bad:?}");
        }
    }
}
