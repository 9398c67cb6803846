//! The array's Zenoh runtime layout (`transport::zenoh::runtime`) as Zenoh itself reads it: a
//! process that opens a real session after `configure_array_process` runs Zenoh on its `app`
//! runtime alone (no rx, tx, acceptor or net threads), and a `ZENOH_RUNTIME` the user set
//! wins. Zenoh reads the variable once per process, so each case is a child process of this
//! test (no test harness: `main` is ours, and the children set their environment before any
//! thread exists).
//!
//! A new thread names itself only once it runs: until then `/proc` shows it under this
//! binary's name. So the threads are read again until none is still unnamed and the case's
//! condition holds, or 10 s have passed; the assertions then judge the last reading.

use mrfa_shared::transport::zenoh::{Router, Zenoh, ZenohOptions, runtime};
use std::process::Command;
use std::time::{Duration, Instant};

const CASE: &str = "MRFA_ZENOH_RUNTIME_CASE";

/// Names of this process's threads (`/proc/self/task/*/comm`).
fn thread_names() -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir("/proc/self/task")
        .expect("/proc/self/task")
        .flatten()
        .filter_map(|t| std::fs::read_to_string(t.path().join("comm")).ok())
        .map(|n| n.trim().to_string())
        .collect();
    names.sort();
    names
}

/// Threads of one Zenoh runtime ("app", "rx", …): tokio names its workers and its blocking
/// threads alike `{runtime}-{n}`.
fn threads_of(names: &[String], runtime: &str) -> usize {
    names.iter().filter(|n| n.strip_prefix(runtime).and_then(|r| r.strip_prefix('-')).is_some_and(|r| r.parse::<u32>().is_ok())).count()
}

/// This process's own name: what a thread shows in `/proc` before it has named itself.
fn own_name() -> String {
    std::fs::read_to_string("/proc/self/comm").expect("/proc/self/comm").trim().to_string()
}

/// A hub and a peer linked to it, as an array's process has; returns the threads meanwhile,
/// once every thread but `main` has named itself and `ready` holds (or after 10 s).
fn threads_with_a_session(ready: impl Fn(&[String]) -> bool) -> Vec<String> {
    let router = Router::loopback_hub(&[]).expect("a loopback router");
    let opts = ZenohOptions { connect: router.listen.clone(), ..Default::default() };
    let _peer = Zenoh::new("zrt", "agent-1", &opts).expect("a peer session");
    let me = own_name();
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let names = thread_names();
        let unnamed = names.iter().filter(|n| **n == me).count();
        if (unnamed <= 1 && ready(&names)) || Instant::now() >= deadline {
            return names;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn child(case: &str) {
    match case {
        "default" => {
            assert_eq!(runtime::configure_array_process(), runtime::ARRAY_RUNTIME);
            let names = threads_with_a_session(|n| threads_of(n, "app") >= 1);
            assert!(threads_of(&names, "app") >= 1, "Zenoh runs on app: {names:?}");
            for other in ["rx", "tx", "acc", "net"] {
                assert_eq!(threads_of(&names, other), 0, "no {other} thread (handed over to app): {names:?}");
            }
        }
        "user" => {
            assert_eq!(runtime::configure_array_process(), "(app: (worker_threads: 2))", "the user's layout is kept");
            let names = threads_with_a_session(|n| threads_of(n, "app") >= 2 && threads_of(n, "rx") >= 2);
            assert!(threads_of(&names, "app") >= 2, "two app workers: {names:?}");
            assert!(threads_of(&names, "rx") >= 2, "Zenoh's default rx runtime, not handed over: {names:?}");
        }
        other => panic!("{CASE}={other}: unknown case"),
    }
}

fn main() {
    if let Ok(case) = std::env::var(CASE) {
        child(&case);
        return;
    }
    // `cargo test -- --list` and filters: the two cases are this binary's only test.
    if std::env::args().any(|a| a == "--list") {
        println!("zenoh_runtime: test");
        return;
    }
    let me = std::env::current_exe().expect("this test's binary");
    for (case, env) in [("default", None), ("user", Some("(app: (worker_threads: 2))"))] {
        let mut c = Command::new(&me);
        c.env(CASE, case);
        match env {
            Some(v) => c.env(runtime::RUNTIME_ENV, v),
            None => c.env_remove(runtime::RUNTIME_ENV),
        };
        let status = c.status().expect("spawn the case");
        assert!(status.success(), "case {case}: {status}");
        println!("zenoh runtime layout, case {case}: ok");
    }
}
