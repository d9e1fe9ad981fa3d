use super::*;

const SAMPLE: &str = r#"
name = "test arm"
source = "made up"
[units]
length = "mm"
angle = "deg"
[base]
xyz = [1.0, 2.0, 3.0]
rpy = [0.1, 0.2, 0.3]
[tool]
xyz = [0.0, 0.0, 100.0]
[[joint]]
a = 0.0
d = 400.0
alpha = -90.0
limits = [-170.0, 170.0]
[[joint]]
convention = "dh"
a = 450.0
d = 0.0
alpha = 0.0
beta = 0.01
[[joint]]
convention = "mdh"
a = 50.0
d = 0.0
alpha = 90.0
theta = 1.5
[[joint]]
convention = "ets"
chain = "tz(400) rz(q+0.25) rx(-90)"
[[joint]]
type = "prismatic"
a = 0.0
d = 10.0
alpha = 90.0
[identify]
params = ["a*", "base.*"]
"#;

fn err(text: &str) -> String {
    Robot::from_toml_str(text, "bad.toml")
        .unwrap_err()
        .to_string()
}

#[test]
fn reads_every_convention() {
    let r = Robot::from_toml_str(SAMPLE, "t.toml").unwrap();
    assert_eq!(r.dof(), 5);
    assert_eq!(r.joints[2].convention, Convention::Mdh);
    assert_eq!(r.joints[3].chain.len(), 3);
    assert_eq!(r.joints[4].kind, JointType::Prismatic);
    assert_eq!(r.get_param("link4.e2"), Some(0.25));
    assert_eq!(r.get_param("beta2"), Some(0.01));
    assert_eq!(r.get_param("base.rz"), Some(0.3));
    assert_eq!(r.param_id("theta3"), Some(ParamId::Row(2, RowField::Theta)));
    assert_eq!(r.param_id("link4.e2"), Some(ParamId::Ets(3, 1)));
    assert_eq!(r.param_id("tool.rx"), Some(ParamId::Tool(3)));
    for bad in ["beta3", "a4", "link3.e1", "theta03", "base.w", "q1.c1", ""] {
        assert_eq!(r.param_id(bad), None, "{bad}");
        assert!(r.get_param(bad).is_none(), "{bad}");
        let mut m = r.clone();
        let e = m.set_param(bad, 1.0).unwrap_err().to_string();
        assert!(
            e.contains("unknown parameter") && e.contains("kincal robot show"),
            "{e}"
        );
        assert_eq!(m, r);
    }
    assert!(!r.clone().set_value(ParamId::Term(0), 1.0));
    assert!(!r.clone().set_value(ParamId::Row(3, RowField::A), 1.0));
    assert!(!r.clone().set_value(ParamId::Row(2, RowField::Beta), 1.0));
    assert!(!r.clone().set_value(ParamId::Base(6), 1.0));
    // Every compiled parameter's handle resolves from its name, reads the file's number, and
    // setting it moves exactly its own chain element.
    let (chain0, params) = r.compile();
    for p in &params {
        assert_eq!(r.param_id(&p.name), Some(p.id), "{}", p.name);
        let v = r.value(p.id).unwrap();
        assert_eq!(
            chain0.elements[p.element].value,
            r.units.to_internal(p.quantity, v)
        );
        let mut m = r.clone();
        assert!(m.set_value(p.id, v + 1.0));
        let c = m.chain();
        for (k, (a, b)) in chain0.elements.iter().zip(&c.elements).enumerate() {
            assert_eq!(
                a.value != b.value,
                k == p.element,
                "{} moves element {k}",
                p.name
            );
        }
    }
    let (chain, params) = r.compile();
    assert_eq!(chain.joints, 5);
    assert_eq!(params.len(), 6 + 5 + 5 + 4 + 3 + 5 + 6);
    assert!(params.iter().any(|p| p.name == "link4.e3"));
}

#[test]
fn calibrated_file_reads_back_to_the_same_numbers() {
    let r = Robot::from_toml_str(SAMPLE, "t.toml").unwrap();
    let r2 = r
        .with_errors([
            ("a2", 0.123456789),
            ("link4.e2", -1e-7),
            ("tool.z", 0.1),
            ("beta2", 1e-3),
        ])
        .unwrap();
    let text = r2.to_toml_string();
    let back = Robot::from_toml_str(&text, "t2.toml").unwrap();
    assert_eq!(back.joints, r2.joints);
    assert_eq!(back.base, r2.base);
    assert_eq!(back.tool, r2.tool);
    assert_eq!(back.identify, r2.identify);
    assert_eq!(back.compile().0, r2.compile().0);
    // The same in metres and radians.
    let m = SAMPLE
        .replace("length = \"mm\"", "length = \"m\"")
        .replace("angle = \"deg\"", "angle = \"rad\"");
    let r = Robot::from_toml_str(&m, "m.toml").unwrap();
    let back = Robot::from_toml_str(&r.to_toml_string(), "m2.toml").unwrap();
    assert_eq!(back.units, r.units);
    assert_eq!(back.joints, r.joints);
}

#[test]
fn calibrated_file_records_and_rebuilds_its_nominal_robot() {
    let nominal = Robot::from_toml_str(SAMPLE, "t.toml").unwrap();
    assert!(nominal.nominal_from_record().is_none());
    let mut cal = nominal
        .with_errors([("a2", 0.25), ("link4.e2", -1e-4), ("base.x", 2800.0)])
        .unwrap();
    let record = Robot::nominal_record(&nominal, &cal);
    assert_eq!(
        record.keys().collect::<Vec<_>>(),
        ["a2", "base.x", "link4.e2"]
    );
    let mut info = toml::Table::new();
    info.insert("nominal".into(), record.into());
    cal.calibration = Some(info);
    let back = Robot::from_toml_str(&cal.to_toml_string(), "cal.toml").unwrap();
    let rebuilt = back.nominal_from_record().unwrap();
    assert_eq!(rebuilt.compile().0, nominal.compile().0);
    assert_eq!(rebuilt.base, nominal.base);
    assert!(rebuilt.calibration.is_none());
}

#[test]
fn a_bad_nominal_record_names_its_line() {
    let head = "name = \"x\"\n[[joint]]\na = 0.0\nd = 0.0\nalpha = 0.0\n[calibration]\nlog = \"l.csv\"\n[calibration.nominal]\n";
    let e = err(&format!("{head}a1 = \"long\"\n"));
    assert!(
        e.starts_with("bad.toml:9:") && e.contains("[calibration.nominal]"),
        "{e}"
    );
    let e = err(&format!("{head}a1 = nan\n"));
    assert!(e.starts_with("bad.toml:9:6") && e.contains("finite"), "{e}");
    let e = err(&format!("{head}a1 = 1.0\nzeta3 = 2.0\n"));
    assert!(
        e.starts_with("bad.toml:10:9") && e.contains("zeta3") && e.contains("no such parameter"),
        "{e}"
    );
}

#[test]
fn units_scale_the_chain() {
    let mm = Robot::from_toml_str(SAMPLE, "t.toml").unwrap();
    // Same robot written in metres: every length divided by 1000.
    let text = SAMPLE
        .replace("length = \"mm\"", "length = \"m\"")
        .replace("[1.0, 2.0, 3.0]", "[0.001, 0.002, 0.003]")
        .replace("[0.0, 0.0, 100.0]", "[0.0, 0.0, 0.1]")
        .replace("d = 400.0", "d = 0.4")
        .replace("a = 450.0", "a = 0.45")
        .replace("a = 50.0", "a = 0.05")
        .replace("d = 10.0", "d = 0.01")
        .replace("tz(400)", "tz(0.4)");
    let m = Robot::from_toml_str(&text, "m.toml").unwrap();
    let q = [0.1, 0.2, 0.3, 0.4, 5.0];
    let mut qm = q;
    qm[4] = m.units.len_out(5.0);
    let a = mm.chain().fk(&mm.joints_in(&q));
    let b = m.chain().fk(&m.joints_in(&qm));
    assert!((a.p - b.p).norm() < 1e-9, "{:?} {:?}", a.p, b.p);
}

#[test]
fn bad_input_names_line_and_column() {
    let e = err("name = \"x\"\n[[joint]]\nconvention = \"dhh\"\na = 0.0\nd = 0.0\nalpha = 0.0\n");
    assert!(
        e.starts_with("bad.toml:3:") && e.contains("unknown variant"),
        "{e}"
    );
    let e = err("name = \"x\"\n[[joint]]\na = 0.0\nalpha = 0.0\n");
    assert!(
        e.contains("bad.toml:2") && e.contains("missing field 'd'"),
        "{e}"
    );
    let e = err("name = \"x\"\n[[joint]]\na = \"long\"\nd = 0.0\nalpha = 0.0\n");
    assert!(e.contains("bad.toml:3:") && e.contains("expected"), "{e}");
    let e = err("name = \"x\"\n[[joint]]\na = nan\nd = 0.0\nalpha = 0.0\n");
    assert!(e.contains("bad.toml:3:5") && e.contains("finite"), "{e}");
    let e = err("name = \"x\"\n[[joint]]\nconvention = \"ets\"\nchain = \"tz(1) rq(q)\"\n");
    assert!(
        e.contains("bad.toml:4:16") && e.contains("expected one of tx"),
        "{e}"
    );
    let e =
        err("name = \"x\"\n[units]\nlength = \"inch\"\n[[joint]]\na = 0.0\nd = 0.0\nalpha = 0.0\n");
    assert!(
        e.contains("bad.toml:3:10") && e.contains("unknown length unit 'inch'"),
        "{e}"
    );
    let e = err("name = \"x\"\n[[joint]]\na = 0.0\nd = 0.0\nalpha = 0.0\n[identify]\nparams = [\"a1\", \"zeta9\"]\n");
    assert!(e.contains("bad.toml:7:") && e.contains("zeta9"), "{e}");
    let e = err("name = \"x\"\n[[joint]]\na = 0.0\nd = 0.0\nalpha = 0.0\nalhpa = 1.0\n");
    assert!(
        e.contains("bad.toml:6:") && e.contains("unknown field"),
        "{e}"
    );
    let e = err("name = \"x\"\n[[joint]]\nconvention = \"ets\"\nchain = \"tz(1) rx(2)\"\n");
    assert!(e.contains("exactly one element"), "{e}");
    let e = err("name = \"x\"\n");
    assert!(e.contains("no [[joint]]"), "{e}");
}

#[test]
fn default_set_uses_beta_for_parallel_axes() {
    let r = Robot::from_toml_str(SAMPLE, "t.toml").unwrap();
    let names = crate::params::default_names(&r);
    // Joint 2 (alpha = 0) is parallel to joint 3's axis? Joint 3 is mdh with alpha 90: not
    // parallel, so beta2 is out and d2 is in.
    assert!(names.contains(&"d2".to_string()));
    assert!(!names.contains(&"beta2".to_string()));
    let planar = "name = \"p\"\n[[joint]]\na = 300.0\nd = 0.0\nalpha = 0.0\n[[joint]]\na = 200.0\nd = 0.0\nalpha = 0.0\n";
    let r = Robot::from_toml_str(planar, "p.toml").unwrap();
    let names = crate::params::default_names(&r);
    assert!(
        names.contains(&"beta1".to_string()) && !names.contains(&"d1".to_string()),
        "{names:?}"
    );
    assert!(names.contains(&"d2".to_string()) && !names.contains(&"beta2".to_string()));
}

#[test]
fn params_selection_with_patterns() {
    let r = Robot::from_toml_str(SAMPLE, "t.toml").unwrap();
    let set = crate::params::select(&r, None, "t.toml").unwrap();
    assert_eq!(
        set.names()[..6],
        ["base.x", "base.y", "base.z", "base.rz", "base.ry", "base.rx"]
    );
    let list = vec![
        "default".to_string(),
        "-tool.*".to_string(),
        "-base.r?".to_string(),
    ];
    let set = crate::params::select(&r, Some(&list), "--params").unwrap();
    assert!(set
        .names()
        .iter()
        .all(|n| !n.starts_with("tool.") && !n.starts_with("base.r")));
    let e = crate::params::select(&r, Some(&["q7".to_string()]), "--params")
        .unwrap_err()
        .to_string();
    assert!(e.contains("'q7' does not exist"), "{e}");
}

mod jacobian_of_named_parameters {
    use super::*;
    use crate::kinematics::{rotation_vector, Twist};
    use proptest::prelude::*;

    /// A random robot TOML: 2-7 joints, each dh, mdh or ets, revolute or prismatic, in mm or m
    /// and deg or rad, with a base and a tool.
    fn robot_text() -> impl Strategy<Value = String> {
        let joint = (
            0..3usize,
            any::<bool>(),
            prop::array::uniform5(-1.0f64..1.0),
        );
        (
            prop::collection::vec(joint, 2..7),
            any::<bool>(),
            any::<bool>(),
            prop::array::uniform6(-1.0f64..1.0),
            prop::array::uniform6(-1.0f64..1.0),
        )
            .prop_map(|(joints, metres, radians, base, tool)| {
                let l = if metres { 0.001 } else { 1.0 };
                let a = if radians { 1.0 } else { 57.29577951308232 };
                let mut s = format!(
                    "name = \"random\"\n[units]\nlength = \"{}\"\nangle = \"{}\"\n",
                    if metres { "m" } else { "mm" },
                    if radians { "rad" } else { "deg" }
                );
                s += &format!(
                    "[base]\nxyz = [{}, {}, {}]\nrpy = [{}, {}, {}]\n",
                    base[0] * 500.0 * l, base[1] * 500.0 * l, base[2] * 500.0 * l,
                    base[3] * a, base[4] * a, base[5] * a
                );
                s += &format!(
                    "[tool]\nxyz = [{}, {}, {}]\nrpy = [{}, {}, {}]\n",
                    tool[0] * 100.0 * l, tool[1] * 100.0 * l, tool[2] * 100.0 * l,
                    tool[3] * a, tool[4] * a, tool[5] * a
                );
                for (conv, prismatic, v) in joints {
                    s += "[[joint]]\n";
                    if prismatic && conv != 2 {
                        s += "type = \"prismatic\"\n";
                    }
                    match conv {
                        0 | 1 => {
                            s += &format!(
                                "convention = \"{}\"\na = {}\nd = {}\nalpha = {}\ntheta = {}\n",
                                if conv == 0 { "dh" } else { "mdh" },
                                v[0] * 400.0 * l, v[1] * 400.0 * l, v[2] * 3.0 * a, v[3] * 3.0 * a
                            );
                            if conv == 0 {
                                s += &format!("beta = {}\n", v[4] * 0.1 * a);
                            }
                        }
                        _ => {
                            s += &format!(
                                "convention = \"ets\"\nchain = \"tz({}) ry({}) rz(q+{}) tx({}) rx({})\"\n",
                                v[0] * 400.0 * l, v[4] * a, v[3].abs() * a, v[1] * 400.0 * l, v[2] * 3.0 * a
                            );
                        }
                    }
                }
                s
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

        /// d(tool pose)/d(parameter) from the closed form equals central differences of the
        /// robot file's own numbers (file units, converted), for every named parameter.
        #[test]
        fn matches_central_differences_in_file_units(text in robot_text(), qs in prop::collection::vec(-2.0f64..2.0, 7)) {
            let robot = Robot::from_toml_str(&text, "random.toml").unwrap();
            let (chain, params) = robot.compile();
            let q: Vec<f64> = qs[..robot.dof()].to_vec();
            let which: Vec<usize> = params.iter().map(|p| p.element).collect();
            let mut tw = vec![Twist::default(); which.len()];
            chain.fk_jacobian(&q, &which, &mut tw);
            for (k, p) in params.iter().enumerate() {
                let v = robot.value(p.id).unwrap();
                // Step of 1e-4 mm or 1e-6 rad, in file units.
                let h = robot.units.to_file(p.quantity, if p.quantity == crate::units::Quantity::Length { 1e-4 } else { 1e-6 });
                let mut rp = robot.clone();
                prop_assert!(rp.set_value(p.id, v + h));
                let mut rm = robot.clone();
                prop_assert!(rm.set_value(p.id, v - h));
                let (fp, fm) = (rp.chain().fk(&q), rm.chain().fk(&q));
                let step = robot.units.to_internal(p.quantity, 2.0 * h);
                let dp = (fp.p - fm.p) / step;
                let dr = rotation_vector(&(fp.r * fm.r.transpose())) / step;
                prop_assert!((dp - tw[k].lin).norm() <= 1e-6 * (1.0 + tw[k].lin.norm()), "{}: {:?} vs {:?}", p.name, dp, tw[k].lin);
                prop_assert!((dr - tw[k].ang).norm() <= 1e-6, "{}: {:?} vs {:?}", p.name, dr, tw[k].ang);
            }
        }
    }
}
