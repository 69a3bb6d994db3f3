//! The binary starts, lists its subcommands and rejects bad flags with clap's exit code. Being
//! an integration test, it also makes `cargo test` build the binary the `tests/` crate drives.

use std::process::Command;

fn clothfit(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_clothfit"))
        .args(args)
        .output()
        .expect("binary runs")
}

#[test]
fn help_lists_the_subcommands() {
    let out = clothfit(&["--help"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for sub in ["synth", "simulate"] {
        assert!(text.contains(sub), "help lacks `{sub}`:\n{text}");
    }
}

#[test]
fn unknown_flags_exit_with_usage_error() {
    let out = clothfit(&["synth", "--out", "x", "--frobnicate"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--frobnicate"));
}
