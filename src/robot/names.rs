//! Parameter names: the patterns that select them (`alpha*`, `base.?`) and the hint that tells a
//! user how a robot's parameters are named. Here, below [`crate::params`], so that reading a robot
//! file (its `[identify]` table, its `[calibration.nominal]` record) needs nothing above `robot`.

use super::Robot;

/// Glob match with `*` (any run) and `?` (one character).
pub fn glob(pattern: &str, name: &str) -> bool {
    fn rec(p: &[char], n: &[char]) -> bool {
        match (p.first(), n.first()) {
            (None, None) => true,
            (Some('*'), _) => rec(&p[1..], n) || (!n.is_empty() && rec(p, &n[1..])),
            (Some('?'), Some(_)) => rec(&p[1..], &n[1..]),
            (Some(a), Some(b)) if a == b => rec(&p[1..], &n[1..]),
            _ => false,
        }
    }
    // A plain name (no wildcard) matches itself only: compared without the two allocations.
    if !pattern.contains(['*', '?']) {
        return pattern == name;
    }
    let p: Vec<char> = pattern.chars().collect();
    let n: Vec<char> = name.chars().collect();
    rec(&p, &n)
}

/// The names among `names` that a pattern (a name or glob) matches.
pub fn expand_pattern(pattern: &str, names: &[String]) -> Vec<String> {
    let pattern = pattern.trim();
    if pattern == "default" || pattern == "all" {
        return names.to_vec();
    }
    names.iter().filter(|n| glob(pattern, n)).cloned().collect()
}

/// Whether a pattern matches any of `names` ([`expand_pattern`] is not empty), without
/// collecting the matches.
pub fn matches_any(pattern: &str, names: &[String]) -> bool {
    let pattern = pattern.trim();
    if pattern == "default" || pattern == "all" {
        return !names.is_empty();
    }
    names.iter().any(|n| glob(pattern, n))
}

/// A sentence telling the user how this robot's parameters are named.
pub fn naming_hint(robot: &Robot) -> String {
    let names = robot.param_names();
    let first_joint: Vec<&String> = names
        .iter()
        .filter(|n| !n.starts_with("base."))
        .take(5)
        .collect();
    format!(
        "this robot's parameters are named like {} ... and base.x..base.rz, tool.x..tool.rz (see `kincal robot show`)",
        first_joint.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn globs() {
        assert!(glob("alpha*", "alpha3"));
        assert!(glob("base.*", "base.rz"));
        assert!(!glob("base.*", "tool.x"));
        assert!(glob("a?", "a2"));
        assert!(!glob("a?", "alpha2"));
        assert!(glob("*", "x"));
        assert!(glob("d4", "d4"));
        assert!(!glob("d4", "d41"));
        assert!(!glob("d", "d4"));
        let names = ["a1".to_string(), "d4".to_string()];
        for p in ["a1", " d4 ", "a*", "?4", "all", "default", "x", "a?1", "*5"] {
            assert_eq!(
                matches_any(p, &names),
                !expand_pattern(p, &names).is_empty(),
                "{p}"
            );
        }
        assert!(!matches_any("all", &[]));
    }
}
