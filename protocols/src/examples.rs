//! The protocol files that ship (`protocols/examples/`): one per protocol, with the paper's
//! values where it gives them and comments citing it. `tbm protocol list|show|new` serves them;
//! a test ties each to [`ProtocolSpec::all_defaults`](crate::protocol::ProtocolSpec::all_defaults)
//! (but idle's duration, which lets it run headless).

/// `(protocol name, file text)` of every example, in the order of the paper's procedure
/// (sect. 2.2) and then the simulation's ramp (sect. 2.5.12).
pub const EXAMPLES: [(&str, &str); 5] = [
    ("idle", include_str!("../examples/idle.toml")),
    (
        "length_setup",
        include_str!("../examples/length_setup.toml"),
    ),
    ("static_hold", include_str!("../examples/static_hold.toml")),
    (
        "cyclic_flexion",
        include_str!("../examples/cyclic_flexion.toml"),
    ),
    ("torque_ramp", include_str!("../examples/torque_ramp.toml")),
];

/// The example of the protocol `name`.
pub fn example(name: &str) -> Option<&'static str> {
    EXAMPLES.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// What the example says it is: its first comment line, without the `# `.
pub fn summary(text: &str) -> &str {
    text.lines()
        .next()
        .and_then(|l| l.strip_prefix("# "))
        .unwrap_or("")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::ProtocolSpec;
    use crate::protocol::idle::IdleParams;

    /// Every example parses, names its own protocol and holds the defaults (the paper's values).
    #[test]
    fn every_example_is_its_protocol_with_the_defaults() {
        let names: Vec<_> = ProtocolSpec::all_defaults()
            .iter()
            .map(|s| s.name())
            .collect();
        let examples: Vec<_> = EXAMPLES.iter().map(|(n, _)| *n).collect();
        assert_eq!(examples, names, "one example per protocol");
        for (spec, (name, text)) in ProtocolSpec::all_defaults().into_iter().zip(EXAMPLES) {
            let parsed = ProtocolSpec::from_toml(text).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(parsed.name(), name);
            let expected = match spec {
                ProtocolSpec::Idle(_) => ProtocolSpec::Idle(IdleParams {
                    duration_s: Some(30.0),
                }),
                other => other,
            };
            assert_eq!(parsed, expected, "{name}");
            assert!(!summary(text).is_empty(), "{name} says what it is");
        }
        assert!(example("cyclic_flexion").unwrap().contains("sect. 2.2"));
        assert!(example("nonsense").is_none());
    }
}
