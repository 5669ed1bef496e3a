//! Child processes of a multi-process test: start with piped output, signal, stop within a
//! bound (SIGTERM, then SIGKILL), wait with a timeout that fails the test loudly.

use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Starts `program` with `args`, stdout and stderr piped (read them with [`finish`]).
pub fn spawn(program: impl AsRef<Path>, args: &[&str]) -> Child {
    let program = program.as_ref();
    Command::new(program)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|error| panic!("cannot start {}: {error}", program.display()))
}

/// Sends `signal` (e.g. `libc::SIGTERM`) to `child`.
pub fn signal(child: &Child, signal: i32) {
    // SAFETY: plain kill(2) on our own child, not yet reaped (we hold its Child).
    let result = unsafe { libc::kill(child.id() as libc::pid_t, signal) };
    assert_eq!(result, 0, "kill({}, {signal}) failed", child.id());
}

/// Waits for `child` up to `timeout`; past it kills the child and panics with its stderr.
pub fn finish(mut child: Child, timeout: Duration) -> Output {
    let deadline = Instant::now() + timeout;
    loop {
        match child.try_wait() {
            Ok(Some(_)) => break,
            Ok(None) if Instant::now() > deadline => {
                child.kill().ok();
                let output = child.wait_with_output().expect("reap the killed child");
                panic!(
                    "process did not finish in {timeout:?}; stderr: {}",
                    String::from_utf8_lossy(&output.stderr)
                );
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(error) => panic!("waiting for a child: {error}"),
        }
    }
    child
        .wait_with_output()
        .expect("collect the child's output")
}

/// Stops `child`: SIGTERM, up to `grace` for it to exit, then SIGKILL. Returns its output.
pub fn stop(mut child: Child, grace: Duration) -> Output {
    if matches!(child.try_wait(), Ok(None)) {
        signal(&child, libc::SIGTERM);
        let deadline = Instant::now() + grace;
        while matches!(child.try_wait(), Ok(None)) && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(20));
        }
        if matches!(child.try_wait(), Ok(None)) {
            child.kill().ok();
        }
    }
    child
        .wait_with_output()
        .expect("collect the child's output")
}
