//! Standard output read by a filter that stops early (`radalign config
//! --defaults | head -1`): the command ends quietly with status 0, not with
//! a panic or an error message.

use std::process::{Command, Stdio};

mod common;
use common::bin;

#[test]
fn a_closed_pipe_ends_the_command_quietly() {
    for args in [["config", "--defaults"], ["config", "--schema"]] {
        // A pipe whose reader is gone before anything is written: every
        // write fails with EPIPE, whatever the timing.
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let out = Command::new(bin())
            .args(args)
            .stdout(Stdio::from(writer))
            .stderr(Stdio::piped())
            .output()
            .expect("run radalign");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{args:?}: {:?}: {stderr}", out.status);
        assert!(stderr.is_empty(), "{args:?}: {stderr}");
    }
}
