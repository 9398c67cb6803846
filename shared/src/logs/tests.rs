use super::*;

fn written<R: Serialize>(header: &[String], rows: &[R]) -> Vec<u8> {
    let mut log = CsvLog::new(Vec::new(), "mem.csv", header).unwrap();
    for r in rows {
        log.write(r).unwrap();
    }
    log.into_inner().unwrap()
}

fn truth(tick: u64, w: Vec<Option<f64>>) -> TruthRecord {
    TruthRecord {
        tick,
        t_s: round_us(tick as f64 * 0.001),
        z_m: 1.0 + 1e-13,
        qw: 1.0,
        grounded: tick == 0,
        motor_output: w,
        ..Default::default()
    }
}

#[test]
fn truth_round_trips_with_a_released_module() {
    let rows = vec![truth(0, vec![Some(0.5), Some(0.25)]), truth(301, vec![Some(0.125), None])];
    let bytes = written(&truth_header(&[1, 4]), &rows);
    let text = String::from_utf8(bytes.clone()).unwrap();
    assert!(text.starts_with("tick,t_s,x_m,y_m,z_m,qw,qx,qy,qz,p_rad_s,q_rad_s,r_rad_s,com_lx_m,com_ly_m,grounded,w_1,w_4\n"), "{text}");
    assert!(text.contains("301,0.301,"), "times rounded to the µs: {text}");
    assert!(text.ends_with(",0,0.125,\n"), "flag as 0/1, a released module's column empty: {text}");
    let back: Vec<TruthRecord> =
        parse(&bytes, "truth.csv", Header::PerModule(&TRUTH_COLUMNS, "w_")).unwrap().into_iter().map(|(_, r)| r).collect();
    assert_eq!(back, rows, "every number exact");
}

#[test]
fn applied_and_commands_round_trip_and_read_by_name() {
    let a = AppliedRecord {
        line: 0,
        t_s: 0.002,
        tick: 2,
        id: 4,
        u: 0.4321,
        epoch: 131067,
        leader: 4,
        setpoint_tick: 1,
        command_tick: 1,
        hold: 1,
        membership_version: 3,
    };
    let bytes = written(&APPLIED_COLUMNS.map(String::from), std::slice::from_ref(&a));
    assert_eq!(parse_applied(&bytes, "applied.csv").unwrap(), vec![AppliedRecord { line: 2, ..a.clone() }]);
    let c = CommandRecord { line: 0, tick: 5, epoch: 131067, leader: 4, version: 1, members: vec![1, 2, 4] };
    let none = CommandRecord { members: vec![], ..c.clone() };
    let bytes = written(&COMMAND_COLUMNS.map(String::from), &[c.clone(), none.clone()]);
    assert_eq!(String::from_utf8_lossy(&bytes), "tick,epoch,leader,membership_version,members\n5,131067,4,1,1;2;4\n5,131067,4,1,\n");
    let back = parse_commands(&bytes, "commands.csv").unwrap();
    assert_eq!(back, vec![CommandRecord { line: 2, ..c }, CommandRecord { line: 3, ..none }]);
}

#[test]
fn member_lists_of_every_length_and_width_round_trip() {
    let wide: Vec<ModuleId> = (0..200).map(|i| 65535 - i).collect(); // past the stack buffer
    for members in [vec![0], vec![7, 10, 65535], (1..=64).collect(), wide] {
        let c = CommandRecord { line: 0, tick: 1, epoch: 2, leader: 3, version: 4, members };
        let bytes = written(&COMMAND_COLUMNS.map(String::from), std::slice::from_ref(&c));
        let text = String::from_utf8_lossy(&bytes).into_owned();
        let want = c.members.iter().map(ToString::to_string).collect::<Vec<_>>().join(";");
        assert!(text.ends_with(&format!(",{want}\n")), "{text}");
        assert_eq!(parse_commands(&bytes, "commands.csv").unwrap(), vec![CommandRecord { line: 2, ..c }]);
    }
}

#[test]
fn a_reordered_named_file_still_reads_right() {
    let text = "membership_version,members,leader,epoch,tick\n1,1;3,4,131067,9\n";
    let back = parse_commands(text.as_bytes(), "commands.csv").unwrap();
    assert_eq!(back, vec![CommandRecord { line: 2, tick: 9, epoch: 131067, leader: 4, version: 1, members: vec![1, 3] }]);
    let e = parse_commands(b"tick,epoch,leader,membership_version,members,extra\n", "commands.csv").unwrap_err();
    assert!(e.to_string().contains("is not"), "{e}");
}

#[test]
fn bad_input_names_file_line_and_field() {
    let header = APPLIED_COLUMNS.join(",");
    let e = parse_applied(format!("{header}\n0.001,1,4,0.5,7,4,0,0,0,1\n0.002,2,4,0.5\n").as_bytes(), "run/applied.csv").unwrap_err();
    assert_eq!(e.to_string(), "run/applied.csv:3: 4 fields, expected 10: truncated or malformed");
    let e = parse_applied(format!("{header}\n0.001,1,4,zero,7,4,0,0,0,1\n").as_bytes(), "applied.csv").unwrap_err().to_string();
    assert!(e.starts_with("applied.csv:2: field u = \"zero\": "), "{e}");
    let e = parse_commands(b"tick,epoch\n", "commands.csv").unwrap_err().to_string();
    assert!(e.starts_with("commands.csv:1: header \"tick,epoch\" is not \"tick,epoch,leader,membership_version,members\""), "{e}");
    let e =
        parse_commands(format!("{}\n5,131067,4,1,1;a\n", COMMAND_COLUMNS.join(",")).as_bytes(), "commands.csv").unwrap_err().to_string();
    assert!(e.starts_with("commands.csv:2: field members = \"1;a\": ") && e.contains("module id \"a\""), "{e}");
    let e = parse::<TruthRecord>(b"", "truth.csv", Header::PerModule(&TRUTH_COLUMNS, "w_")).unwrap_err().to_string();
    assert_eq!(e, "truth.csv:1: empty: no header");
    let h = truth_header(&[1]).join(",") + ",x_9";
    let e = parse::<TruthRecord>(h.as_bytes(), "truth.csv", Header::PerModule(&TRUTH_COLUMNS, "w_")).unwrap_err().to_string();
    assert!(e.contains("is not") && e.contains("w_<id>"), "{e}");
    let h = truth_header(&[1]).join(",");
    let e = parse::<TruthRecord>(
        format!("{h}\n1,0.001,0,0,1,1,0,0,0,0,0,0,0,0,2,0.5\n").as_bytes(),
        "truth.csv",
        Header::PerModule(&TRUTH_COLUMNS, "w_"),
    )
    .unwrap_err()
    .to_string();
    assert_eq!(e, "truth.csv:2: 2 is not a flag (0 or 1)", "a custom check names file, line and value");
}

#[test]
fn trajectory_round_trips() {
    let row = TrajectoryRecord { t_s: 0.001, z_d_m: 1.0, armed: true, u: vec![0.5, 0.25, 0.125], ..Default::default() };
    let dir = std::env::temp_dir().join(format!("mrfa-logs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("trajectory.csv");
    let mut log = CsvLog::create(&path, &trajectory_header(&[1, 2, 3])).unwrap();
    log.write(&row).unwrap();
    log.flush().unwrap();
    drop(log);
    assert_eq!(read_trajectory(&path).unwrap(), vec![row]);
    std::fs::remove_dir_all(&dir).unwrap();
}
