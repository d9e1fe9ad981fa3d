//! Folding the list of held-at-nominal term coefficients for the `identify` summary: a model with
//! maps may hold dozens of spline or compliance coefficients at nominal, which the summary gives
//! as one line per family and joint; the report keeps every coefficient with its reason.

/// The family and joint a term coefficient belongs to, by the naming of docs/spec.md:
/// `q2.spline.*` (splines of joint 2), `q3.s*/c*` (harmonics of joint 3), `c2.*` (lumped
/// compliances of joint 2), `t2x.*` (lumped tilts of joint 2 about x). `None` for chain
/// parameters and for families of one coefficient (`c2`, `t2x` with known masses).
pub fn family_of(name: &str) -> Option<String> {
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    let (head, rest) = name.split_once('.')?;
    let lead = head.chars().next()?;
    match lead {
        'q' if digits(&head[1..]) => {
            if let Some(i) = rest.strip_prefix("spline.") {
                digits(i).then(|| format!("{head}.spline.*"))
            } else if (rest.starts_with('s') || rest.starts_with('c')) && digits(&rest[1..]) {
                Some(format!("{head}.s*/c*"))
            } else {
                None
            }
        }
        'c' | 't' => {
            let joint = if lead == 't' {
                let body = &head[1..];
                let (j, axis) = body.split_at(body.char_indices().last().map_or(0, |(i, _)| i));
                (matches!(axis, "x" | "y" | "z") && digits(j)).then_some(())
            } else {
                digits(&head[1..]).then_some(())
            };
            let mass = rest == "tool" || rest.strip_prefix('m').is_some_and(digits);
            (joint.is_some() && mass).then(|| format!("{head}.*"))
        }
        _ => None,
    }
}

/// Held coefficients listed by name on their family's line up to this many.
pub const NAMED_UP_TO: usize = 8;

/// The summary lines (each indented two spaces, no newline) for the held-at-nominal parameters
/// `held` (name, why), given the names of the parameters identified alongside (`identified`,
/// for each family's total). Chain parameters, and term families with one held coefficient,
/// get a line each (`name: why`); a family with several held coefficients one line:
/// `q2.spline.*: 3 of 24 held at nominal (2 do not affect the measurements, 1 moves with other
/// parameters)`, naming them when there are at most [`NAMED_UP_TO`].
pub fn held_lines(held: &[(&str, &str)], identified: &[&str]) -> Vec<String> {
    let mut groups: Vec<(String, Vec<(&str, &str)>)> = Vec::new();
    for &(name, why) in held {
        if let Some(f) = family_of(name) {
            match groups.iter_mut().find(|g| g.0 == f) {
                Some(g) => g.1.push((name, why)),
                None => groups.push((f, vec![(name, why)])),
            }
        }
    }
    let mut out = Vec::new();
    let mut done: Vec<&str> = Vec::new();
    for &(name, why) in held {
        let family = family_of(name);
        let group = family
            .as_ref()
            .and_then(|f| groups.iter().find(|g| &g.0 == f))
            .filter(|g| g.1.len() > 1);
        let Some((f, members)) = group else {
            out.push(format!("  {name}: {why}"));
            continue;
        };
        if done.contains(&f.as_str()) {
            continue;
        }
        done.push(f);
        let total = members.len()
            + identified
                .iter()
                .filter(|n| family_of(n).as_deref() == Some(f.as_str()))
                .count();
        // Reasons by kind: a dependency on one or more other parameters is one kind.
        let mut kinds: Vec<(&str, usize)> = Vec::new();
        for (_, why) in members {
            let k = if why.starts_with("moves with") {
                "move with other parameters"
            } else if *why == "does not affect the measurements" {
                "do not affect the measurements"
            } else {
                why
            };
            match kinds.iter_mut().find(|x| x.0 == k) {
                Some(x) => x.1 += 1,
                None => kinds.push((k, 1)),
            }
        }
        let reasons: Vec<String> = kinds
            .iter()
            .map(|(k, n)| {
                let k = if *n == 1 {
                    k.replace("do not affect", "does not affect")
                        .replace("move with", "moves with")
                } else {
                    k.to_string()
                };
                format!("{n} {k}")
            })
            .collect();
        let mut line = format!(
            "  {f}: {} of {total} held at nominal ({})",
            members.len(),
            reasons.join(", ")
        );
        if members.len() <= NAMED_UP_TO {
            let names: Vec<&str> = members.iter().map(|m| m.0).collect();
            line.push_str(&format!(": {}", names.join(", ")));
        }
        out.push(line);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn families_by_name() {
        for (n, f) in [
            ("q2.spline.7", Some("q2.spline.*")),
            ("q3.s12", Some("q3.s*/c*")),
            ("q3.c1", Some("q3.s*/c*")),
            ("c2.m3", Some("c2.*")),
            ("c2.tool", Some("c2.*")),
            ("t12y.m3", Some("t12y.*")),
            ("t2x.tool", Some("t2x.*")),
            ("c2", None),
            ("t2x", None),
            ("tool.x", None),
            ("theta2", None),
            ("base.rz", None),
            ("link2.e1", None),
            ("d4", None),
            ("t\u{e4}.m1", None),
            ("q\u{e4}.s1", None),
        ] {
            assert_eq!(family_of(n).as_deref(), f, "{n}");
        }
    }

    #[test]
    fn held_coefficients_fold_one_line_per_family_and_joint() {
        let mut held: Vec<(String, String)> = vec![("d1".into(), "moves with base.z".into())];
        for i in 0..12 {
            held.push((
                format!("q2.spline.{i}"),
                if i < 10 {
                    "does not affect the measurements".into()
                } else {
                    format!("moves with q2.spline.{}", i + 1)
                },
            ));
        }
        held.push(("c1.tool".into(), "does not affect the measurements".into()));
        held.push(("c1.m2".into(), "does not affect the measurements".into()));
        held.push(("q3.s1".into(), "moves with theta3".into()));
        let held: Vec<(&str, &str)> = held.iter().map(|(a, b)| (a.as_str(), b.as_str())).collect();
        let identified = ["q2.spline.12", "q2.spline.13", "c1.m3", "theta2"];
        let lines = held_lines(&held, &identified);
        assert_eq!(
            lines,
            [
                "  d1: moves with base.z",
                "  q2.spline.*: 12 of 14 held at nominal (10 do not affect the measurements, 2 move with other parameters)",
                "  c1.*: 2 of 3 held at nominal (2 do not affect the measurements): c1.tool, c1.m2",
                "  q3.s1: moves with theta3",
            ]
        );
    }
}
