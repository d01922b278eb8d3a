//! One writer per run folder: a second lock attempt is refused at once, naming the folder
//! and the holder; the lock of a killed process does not block a later run; a folder that
//! cannot be written is reported before anything else is done.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use nest_model::{ModelError, RunLock};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nest-run-lock-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    dir
}

/// The tests that take locks run one at a time. A `flock` belongs to the open file
/// description, and a process forked by a parallel test (`Command::spawn`) holds a copy of
/// every descriptor until its `exec` closes them (`O_CLOEXEC`): a lock dropped in that window
/// stays held, and the next `acquire` of the same folder is refused.
static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> MutexGuard<'static, ()> {
    SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

#[test]
fn a_second_writer_is_refused_naming_folder_and_holder() {
    let _serial = serial();
    let dir = temp_dir("second");
    let first = RunLock::acquire(&dir, "cargo xtask train --out first").unwrap();
    match RunLock::acquire(&dir, "cargo xtask train --out second") {
        Err(e @ ModelError::RunLocked { .. }) => {
            let msg = e.to_string();
            assert!(msg.contains(&dir.display().to_string()), "{msg}");
            assert!(
                msg.contains(&format!("pid {} on ", std::process::id())),
                "{msg}"
            );
            assert!(msg.contains("(cargo xtask train --out first)"), "{msg}");
        }
        other => panic!("expected RunLocked, got {other:?}"),
    }
    // Released on drop: the next run takes it and writes its own holder line.
    drop(first);
    let again = RunLock::acquire(&dir, "third").unwrap();
    let text = std::fs::read_to_string(again.path()).unwrap();
    assert!(text.ends_with("(third)\n"), "{text}");
    std::fs::remove_dir_all(&dir).ok();
}

/// The child process of the next test (started by it with `--ignored`): holds the lock
/// until it is killed.
#[test]
#[ignore = "the child process of the_lock_of_a_killed_process_does_not_block_a_later_run"]
fn lock_holder_child() {
    let dir = std::env::var("NEST_RUN_LOCK_CHILD_DIR").unwrap();
    let _lock = RunLock::acquire(std::path::Path::new(&dir), "child").unwrap();
    std::thread::sleep(Duration::from_secs(60));
}

#[test]
fn the_lock_of_a_killed_process_does_not_block_a_later_run() {
    let _serial = serial();
    let dir = temp_dir("killed");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "lock_holder_child",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("NEST_RUN_LOCK_CHILD_DIR", &dir)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    // The child writes its holder line once it holds the lock.
    let started = Instant::now();
    while !std::fs::read_to_string(dir.join("lock")).is_ok_and(|t| t.ends_with("(child)\n")) {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "the child did not take the lock"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let err = RunLock::acquire(&dir, "parent").unwrap_err().to_string();
    assert!(err.contains(&format!("pid {} on ", child.id())), "{err}");
    // SIGKILL: no destructor runs, the lock file stays, the OS releases the lock.
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(dir.join("lock").exists());
    RunLock::acquire(&dir, "parent").unwrap();
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_unwritable_folder_is_reported_naming_it() {
    let _serial = serial();
    let dir = temp_dir("unwritable");
    std::fs::create_dir_all(&dir).unwrap();
    // A regular file where the run folder should be created.
    let blocker = dir.join("file");
    std::fs::write(&blocker, "").unwrap();
    let out = blocker.join("run");
    match RunLock::acquire(&out, "x") {
        Err(ModelError::Checkpoint { path, reason }) => {
            assert_eq!(path, out.display().to_string());
            assert!(reason.contains("cannot create the run folder"), "{reason}");
        }
        other => panic!("expected a checkpoint error, got {other:?}"),
    }
    std::fs::remove_dir_all(&dir).ok();
}
