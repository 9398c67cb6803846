//! Bad array files are rejected with an error that names the file, module and field.

use mrfa_shared::array::ArrayConfig;

const GOOD_MODULES: &str = r#"
[[modules]]
id = 1
cell = [0, 0]
hand = "cw"
[[modules]]
id = 2
cell = [1, 0]
hand = "ccw"
[[modules]]
id = 3
cell = [2, 0]
hand = "cw"
[[modules]]
id = 4
cell = [0, 1]
hand = "ccw"
"#;

fn err(text: &str) -> String {
    ArrayConfig::from_str(text, "bad.toml").map(|_| ()).unwrap_err().to_string()
}

fn assert_names(msg: &str, parts: &[&str]) {
    for p in parts {
        assert!(msg.contains(p), "error {msg:?} should mention {p:?}");
    }
}

#[test]
fn a_good_file_loads() {
    let a = ArrayConfig::from_str(&format!("name = \"ok\"\n{GOOD_MODULES}"), "ok.toml").unwrap();
    assert_eq!(a.modules.len(), 4);
}

#[test]
fn duplicate_ids_are_rejected() {
    let t = format!("name = \"x\"\n{GOOD_MODULES}\n[[modules]]\nid = 2\ncell = [3, 0]\nhand = \"cw\"\n");
    assert_names(&err(&t), &["bad.toml", "module 2", "`id`", "duplicate"]);
}

#[test]
fn two_modules_on_one_cell_are_rejected() {
    let t = format!("name = \"x\"\n{GOOD_MODULES}\n[[modules]]\nid = 5\ncell = [1, 0]\nhand = \"cw\"\n");
    assert_names(&err(&t), &["bad.toml", "module 5", "`cell`", "(1, 0)", "taken by module 2"]);
}

#[test]
fn a_disconnected_module_is_rejected() {
    let t = format!("name = \"x\"\n{GOOD_MODULES}\n[[modules]]\nid = 9\ncell = [5, 5]\nhand = \"cw\"\n");
    assert_names(&err(&t), &["bad.toml", "module 9", "`cell`", "disconnected"]);
}

#[test]
fn fewer_than_four_modules_are_rejected() {
    let t = "name = \"x\"\n[[modules]]\nid = 1\ncell = [0, 0]\nhand = \"cw\"\n[[modules]]\nid = 2\ncell = [1, 0]\nhand = \"ccw\"\n";
    assert_names(&err(t), &["bad.toml", "`modules`", "2 modules", "at least 4"]);
}

#[test]
fn unknown_handedness_is_rejected() {
    let t = format!("name = \"x\"\n{}", GOOD_MODULES.replacen("hand = \"ccw\"", "hand = \"left\"", 1));
    assert_names(&err(&t), &["bad.toml", "module 2", "`hand`", "\"left\""]);
}

#[test]
fn non_positive_or_non_finite_parameters_are_rejected() {
    for (line, field) in [("mass_kg = -0.2", "mass_kg"), ("kf_n = 0.0", "kf_n"), ("side_m = nan", "side_m"), ("ktau_nm = inf", "ktau_nm")] {
        let t = format!("name = \"x\"\n[module]\n{line}\n{GOOD_MODULES}");
        assert_names(&err(&t), &["bad.toml", &format!("`{field}`")]);
    }
}

#[test]
fn unknown_keys_are_rejected_with_their_name() {
    let t = format!("name = \"x\"\ncolour = \"red\"\n{GOOD_MODULES}");
    assert_names(&err(&t), &["bad.toml", "colour"]);
    let t = format!("name = \"x\"\n{}", GOOD_MODULES.replacen("hand = \"cw\"", "hand = \"cw\"\nspin = 3", 1));
    assert_names(&err(&t), &["bad.toml", "spin"]);
}

#[test]
fn a_rank_deficient_layout_is_rejected_and_names_the_lost_axis() {
    // The 3+3 brick with one spin per row: the yaw row is a combination of [1; y; −x].
    let t = r#"name = "brick"
[[modules]]
id = 1
cell = [-1, 0]
hand = "cw"
[[modules]]
id = 2
cell = [0, 0]
hand = "cw"
[[modules]]
id = 3
cell = [1, 0]
hand = "cw"
[[modules]]
id = 4
cell = [-2, 1]
hand = "ccw"
[[modules]]
id = 5
cell = [-1, 1]
hand = "ccw"
[[modules]]
id = 6
cell = [0, 1]
hand = "ccw"
"#;
    assert_names(&err(t), &["bad.toml", "rank 3", "yaw moment tau_z is lost"]);
}

#[test]
fn all_cw_is_rejected_as_yaw_lost() {
    let t = format!("name = \"x\"\n{}", GOOD_MODULES.replace("\"ccw\"", "\"cw\""));
    assert_names(&err(&t), &["rank 3", "yaw moment tau_z is lost"]);
}

#[test]
fn an_origin_outside_the_array_is_rejected() {
    let t = format!("name = \"x\"\norigin = 17\n{GOOD_MODULES}");
    assert_names(&err(&t), &["bad.toml", "`origin`", "17"]);
}

#[test]
fn a_syntax_error_names_the_file_and_line() {
    assert_names(&err("name = \"x\"\n[[modules]\n"), &["bad.toml", "line 2"]);
}
