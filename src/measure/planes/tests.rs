use super::*;
use crate::io::csvlog::parse_table;

const PUMA: &str = include_str!("../../../robots/puma560.toml");

pub(crate) fn puma() -> Robot {
    Robot::from_toml_str(PUMA, "puma560.toml").unwrap()
}

/// Zhong and Lewis Table 4, the induced errors (mm, rad; the OCR's "(0800.0)" for theta5 read as
/// 0.0080).
pub(crate) const TABLE4: [(&str, f64); 23] = [
    ("a1", 1.696),
    ("d1", 0.130),
    ("alpha1", -0.0036),
    ("theta1", -0.0120),
    ("a2", 1.256),
    ("beta2", 0.0106),
    ("alpha2", -0.0011),
    ("theta2", -0.0175),
    ("a3", 0.236),
    ("d3", 0.374),
    ("alpha3", 0.0160),
    ("theta3", -0.0005),
    ("a4", 0.195),
    ("d4", 1.662),
    ("alpha4", -0.0106),
    ("theta4", -0.0048),
    ("a5", -0.955),
    ("d5", -1.367),
    ("alpha5", -0.0130),
    ("theta5", 0.0080),
    ("a6", -1.894),
    ("d6", -1.835),
    ("theta6", 0.0138),
];

/// The PUMA 560 with errors given in mm and rad.
pub(crate) fn with_errors_si(r: &Robot, errors: &[(&str, f64)]) -> Robot {
    let (_, params) = r.compile();
    let conv: Vec<(&str, f64)> = errors
        .iter()
        .map(|(n, e)| {
            let p = params.iter().find(|p| p.name == *n).unwrap();
            (*n, r.units.to_file(p.quantity, *e))
        })
        .collect();
    r.with_errors(conv).unwrap()
}

/// The PUMA 560 with Table 4's errors.
pub(crate) fn table4_robot() -> Robot {
    with_errors_si(&puma(), &TABLE4)
}

fn parse(text: &str) -> Result<Planes> {
    Planes::from_toml_str(text, "p.toml", Units::default())
}

fn err(text: &str) -> String {
    parse(text).unwrap_err().to_string()
}

#[test]
fn parses_planes_and_distance() {
    let p = parse(
        "[[plane]]\nlabel = \"x\"\nnormal = [2.0, 0.0, 0.0]\noffset = -1100.0\n\
         [[plane]]\nlabel = \"z\"\n\
         [[plane]]\nlabel = \"z2\"\n\
         [[distance]]\nplanes = [\"z\", \"z2\"]\nvalue = 25.0\n",
    )
    .unwrap();
    assert_eq!(p.len(), 3);
    assert_eq!(p.planes[0].normal, Some(Vector3::new(1.0, 0.0, 0.0)));
    // normal . p = offset with |normal| = 2: the unit-normal offset is half.
    assert_eq!(p.planes[0].offset, Some(-550.0));
    assert_eq!(p.planes[0].line, 1);
    assert_eq!(p.planes[1].normal, None);
    assert_eq!(p.planes[1].line, 5);
    assert_eq!(p.index("z2"), Some(2));
    assert_eq!(p.distances.len(), 1);
    assert_eq!((p.distances[0].a, p.distances[0].b), (1, 2));
    assert_eq!(p.distances[0].value, 25.0);
    assert_eq!(p.planes[0].offset_name(), "plane.x.offset");
}

#[test]
fn offsets_in_metres_become_mm() {
    let u = Units {
        length: crate::units::LengthUnit::M,
        ..Default::default()
    };
    let p =
        Planes::from_toml_str("[[plane]]\nlabel = \"a\"\noffset = -0.55\n", "p.toml", u).unwrap();
    assert!((p.planes[0].offset.unwrap() + 550.0).abs() < 1e-9);
    // Integers are numbers too.
    let p = parse("[[plane]]\nlabel = \"a\"\nnormal = [0, 0, 1]\noffset = -450\n").unwrap();
    assert_eq!(p.planes[0].offset, Some(-450.0));
}

#[test]
fn plane_file_errors_name_line_and_problem() {
    let e = err("[[plane]]\nlabel = \"x\"\nnormal = [0.0, 0.0, 0.0]\n");
    assert!(e.contains("p.toml:3") && e.contains("zero length"), "{e}");
    let e = err("[[plane]]\nlabel = \"x\"\nnormal = [1.0, 0.0]\n");
    assert!(e.contains("p.toml:3") && e.contains("3 components"), "{e}");
    let e = err("[[plane]]\nlabel = \"x\"\n[[plane]]\nlabel = \"x\"\n");
    assert!(e.contains("p.toml:4") && e.contains("defined twice"), "{e}");
    let e = err("[[plane]]\nlabel = \"a b\"\n");
    assert!(e.contains("p.toml:2") && e.contains("letters"), "{e}");
    let e = err("[[plane]]\nnormal = [1.0, 0.0, 0.0]\n");
    assert!(e.contains("p.toml") && e.contains("label"), "{e}");
    let e = err("[[plane]]\nlabel = \"x\"\nnormls = [1.0, 0.0, 0.0]\n");
    assert!(e.contains("p.toml:3") && e.contains("normls"), "{e}");
    let e = err("");
    assert!(e.contains("no [[plane]]"), "{e}");
    let e = err("[[plane]]\nlabel = \"a\"\n[[distance]]\nplanes = [\"a\", \"b\"]\nvalue = 2.0\n");
    assert!(
        e.contains("p.toml:4") && e.contains("no plane labelled 'b'"),
        "{e}"
    );
    let e = err("[[plane]]\nlabel = \"a\"\n[[plane]]\nlabel = \"b\"\n[[distance]]\nplanes = [\"a\", \"b\"]\nvalue = -2.0\n");
    assert!(e.contains("p.toml:7") && e.contains("positive"), "{e}");
    let e = err("[[plane]]\nlabel = \"a\"\nnormal = [1.0, 0.0, 0.0]\n[[plane]]\nlabel = \"b\"\nnormal = [0.0, 1.0, 0.0]\n[[distance]]\nplanes = [\"a\", \"b\"]\nvalue = 2.0\n");
    assert!(e.contains("not parallel"), "{e}");
    let e = err("[[plane]]\nlabel = \"a\"\noffset = 1.0\n[[plane]]\nlabel = \"b\"\noffset = 3.0\n[[distance]]\nplanes = [\"a\", \"b\"]\nvalue = 2.0\n");
    assert!(e.contains("both have known offsets"), "{e}");
}

fn planes3() -> Planes {
    parse(
        "[[plane]]\nlabel = \"x\"\nnormal = [1.0, 0.0, 0.0]\noffset = -550.0\n\
         [[plane]]\nlabel = \"y\"\nnormal = [0.0, 1.0, 0.0]\n",
    )
    .unwrap()
}

fn table(text: &str) -> Table {
    parse_table(
        text,
        "t.csv",
        &TableSpec::required(&joint_names(6))
            .optional(&["x", "y", "z"])
            .text(&["plane", "id", "set", "region"]),
    )
    .unwrap()
}

#[test]
fn reads_touch_logs() {
    let r = puma();
    let p = planes3();
    let t = touches_from_table(
        &table("id,plane,q1,q2,q3,q4,q5,q6,set\na,y,0,0,0,0,0,90,train\nb,x,10,0,0,0,0,0,test\n"),
        &r,
        &p,
    )
    .unwrap();
    assert_eq!(t.len(), 2);
    assert_eq!(t.plane, vec![1, 0]);
    assert!((t.joints(0)[5] - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
    assert!(t.reported.is_none());
    assert_eq!(&t.meta.ids.as_ref().unwrap()[1], "b");
    assert_eq!(t.meta.lines, vec![2, 3]);
    assert_eq!(t.on_plane(0), vec![1]);
    let s = t.subset(&[1]);
    assert_eq!(s.plane, vec![0]);
    assert_eq!(s.meta.lines, vec![3]);
}

#[test]
fn touch_log_errors() {
    let r = puma();
    let p = planes3();
    let e = touches_from_table(
        &table("plane,q1,q2,q3,q4,q5,q6\ny,0,0,0,0,0,0\nw,0,0,0,0,0,0\n"),
        &r,
        &p,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("t.csv:3") && e.contains("'w'") && e.contains("not in the plane file"),
        "{e}"
    );
    let e = touches_from_table(&table("q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0\n"), &r, &p)
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing column 'plane'"), "{e}");
    let e = touches_from_table(
        &table("plane,q1,q2,q3,q4,q5,q6,x\ny,0,0,0,0,0,0,1\n"),
        &r,
        &p,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("x, y, z"), "{e}");
}

#[test]
fn checks_counts_coverage_and_collinearity() {
    let r = puma();
    let chain = r.chain();
    let p = planes3();
    let mut t = Touches::new(6);
    t.meta.source = "t.csv".into();
    // Plane y has no touches at all.
    for k in 0..5 {
        t.push(
            &[0.1 * k as f64, 0.05 * (k * k) as f64, 0.0, 0.0, 0.0, 0.0],
            0,
        );
    }
    let e = check_touches(&t, &p, &chain, "the log")
        .unwrap_err()
        .to_string();
    assert!(e.contains("plane 'y'") && e.contains("no touches"), "{e}");
    // Three touches on y: too few.
    for k in 0..3 {
        t.push(&[0.2 * k as f64, -0.1 * k as f64, 0.1, 0.0, 0.0, 0.0], 1);
    }
    let e = check_touches(&t, &p, &chain, "the log")
        .unwrap_err()
        .to_string();
    assert!(e.contains("plane 'y'") && e.contains("3 touches"), "{e}");
    // Six touches along one line (the same configuration moved along d of the tool: only q1
    // fixed, a straight radial line is hard to make with joints, so use one repeated point plus
    // tiny motion).
    let mut c = Touches::new(6);
    c.meta.source = "c.csv".into();
    for k in 0..6 {
        c.push(&[0.0, 0.0, 0.0, 0.0, 0.0, 1e-9 * k as f64], 0);
    }
    for k in 0..6 {
        c.push(
            &[
                0.2 * k as f64,
                0.1 * (k * k) as f64 * 0.1,
                0.1,
                0.0,
                0.3,
                0.0,
            ],
            1,
        );
    }
    let e = check_touches(&c, &p, &chain, "the log")
        .unwrap_err()
        .to_string();
    assert!(e.contains("plane 'x'") && e.contains("collinear"), "{e}");
}

/// The paper's three planes (Section 4.1) as `(normal, offset)`.
pub(crate) const PAPER_PLANES: [([f64; 3], f64); 3] = [
    ([1.0, 0.0, 0.0], -550.0),
    ([0.0, 1.0, 0.0], 300.0),
    ([0.0, 0.0, 1.0], -450.0),
];

/// Plane files for the paper's planes: everything known, orientation only, nothing.
pub(crate) const KNOWN: &str = "[[plane]]\nlabel = \"x\"\nnormal = [1, 0, 0]\noffset = -550\n[[plane]]\nlabel = \"y\"\nnormal = [0, 1, 0]\noffset = 300\n[[plane]]\nlabel = \"z\"\nnormal = [0, 0, 1]\noffset = -450\n";
/// Orientation known, offsets unknown.
pub(crate) const ORIENTED: &str = "[[plane]]\nlabel = \"x\"\nnormal = [1, 0, 0]\n[[plane]]\nlabel = \"y\"\nnormal = [0, 1, 0]\n[[plane]]\nlabel = \"z\"\nnormal = [0, 0, 1]\n";
/// Nothing known.
pub(crate) const GENERAL: &str =
    "[[plane]]\nlabel = \"x\"\n[[plane]]\nlabel = \"y\"\n[[plane]]\nlabel = \"z\"\n";

/// `count` touches of each of the paper's planes by `truth`, with probe noise `noise` (mm).
pub(crate) fn paper_touches(truth: &Robot, count: usize, noise: f64, seed: u64) -> Touches {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let planes: Vec<(Vector3<f64>, f64)> = PAPER_PLANES
        .iter()
        .map(|(n, o)| (Vector3::new(n[0], n[1], n[2]), *o))
        .collect();
    let mut t = synth::touch_planes(
        &truth.chain(),
        &truth.limits_internal(),
        &planes,
        count,
        noise,
        &mut rng,
    )
    .unwrap();
    t.meta.source = "sim.csv".into();
    t
}

/// Check that `id` is `truth` scaled by `k` about the base origin and shifted by `c` along base
/// z: tool points agree to `tol` (mm) over random configurations, and every angle of the chain
/// agrees to `tol` (rad) except those listed in `skip`.
pub(crate) fn assert_scaled(id: &Robot, truth: &Robot, k: f64, c: f64, tol: f64, skip: &[&str]) {
    use rand::SeedableRng;
    let (ci, params) = id.compile();
    let ct = truth.chain();
    for p in &params {
        if p.quantity == crate::units::Quantity::Angle && !skip.contains(&p.name.as_str()) {
            let (a, b) = (ci.elements[p.element].value, ct.elements[p.element].value);
            assert!((a - b).abs() < tol, "{}: {a} vs {b}", p.name);
        }
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
    for q in crate::simulate::random_configurations(truth, 50, &mut rng) {
        let (pi, pt) = (ci.fk(&q).p, ct.fk(&q).p * k + Vector3::new(0.0, 0.0, c));
        assert!((pi - pt).norm() < tol, "{pi:?} vs {pt:?}");
    }
}

#[test]
fn touch_logs_round_trip() {
    let r = puma();
    let p = Planes::from_toml_str(KNOWN, "p.toml", Units::default()).unwrap();
    let t = paper_touches(&table4_robot(), 5, 0.0, 2);
    let text = write_touch_log(&r, &p, &t, Some(&r.chain()));
    let back = touches_from_table(
        &parse_table(
            &text,
            "t.csv",
            &TableSpec::required(&joint_names(6))
                .optional(&["x", "y", "z"])
                .text(&["plane", "id", "set", "region"]),
        )
        .unwrap(),
        &r,
        &p,
    )
    .unwrap();
    assert_eq!(back.plane, t.plane);
    for (a, b) in back.q.iter().zip(&t.q) {
        assert!((a - b).abs() < 1e-10, "{a} vs {b}");
    }
    assert!(back.reported.is_some());
}
