//! `robovln config ...` as a user runs it: exit statuses, stdout and one-line errors.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::io::Write;
use std::path::Path;
use std::process::Output;

use robovln_tests::robovln;

fn repo(relative: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(relative)
        .display()
        .to_string()
}

fn stdout(o: &Output) -> String {
    String::from_utf8(o.stdout.clone()).unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8(o.stderr.clone()).unwrap()
}

/// Runs `config check` on `text` and expects exit status 2 with one error line naming the file
/// and `key`; returns that line.
fn check_fails(text: &[u8], key: &str) -> String {
    let mut f = tempfile::Builder::new().suffix(".toml").tempfile().unwrap();
    f.write_all(text).unwrap();
    let path = f.path().display().to_string();
    let o = robovln(&["config", "check", &path]);
    assert_eq!(o.status.code(), Some(2), "stderr: {}", stderr(&o));
    assert!(o.stdout.is_empty(), "a failed check prints no result");
    let err = stderr(&o);
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "one line: {err:?}");
    assert!(lines[0].starts_with(&format!("error: {path}")), "{err}");
    assert!(lines[0].contains(key), "{err} lacks {key}");
    assert!(!err.contains("panicked"));
    lines[0].to_owned()
}

#[test]
fn config_default_prints_the_default_file_byte_for_byte() {
    let o = robovln(&["config", "default"]);
    assert_eq!(o.status.code(), Some(0));
    let file = std::fs::read(repo("configs/default.toml")).unwrap();
    assert_eq!(o.stdout, file);
}

#[test]
fn shipped_configs_check_and_print_their_hash() {
    let mut hashes = Vec::new();
    for name in [
        "configs/default.toml",
        "configs/paper.toml",
        "configs/realtime.toml",
    ] {
        let path = repo(name);
        let o = robovln(&["config", "check", &path]);
        assert_eq!(o.status.code(), Some(0), "{name}: {}", stderr(&o));
        let out = stdout(&o);
        let (hash, file) = out.trim_end().split_once("  ").unwrap();
        assert_eq!(hash.len(), 64);
        assert_eq!(file, path);
        hashes.push(hash.to_owned());
    }
    assert_ne!(hashes[0], hashes[1]);
    assert_ne!(hashes[1], hashes[2]);
    // The default file's hash is the hash of the defaults themselves.
    let o = robovln(&["config", "show"]);
    assert!(stdout(&o).starts_with(&format!("# effective config, sha256 {}\n", hashes[0])));
}

#[test]
fn check_json_is_one_object() {
    let o = robovln(&["config", "check", &repo("configs/paper.toml"), "--json"]);
    assert_eq!(o.status.code(), Some(0));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["valid"], true);
    assert_eq!(v["hash"].as_str().unwrap().len(), 64);
}

#[test]
fn unknown_key_exits_2() {
    let line = check_fails(b"[timing]\nrate_hz = 30\nrate_hzz = 3\n", "timing.rate_hzz");
    assert!(line.contains(":3:"), "{line}");
}

#[test]
fn wrong_type_exits_2() {
    let line = check_fails(b"[timing]\nrate_hz = \"fast\"\n", "timing.rate_hz");
    assert!(
        line.contains(":2:") && line.contains("invalid type"),
        "{line}"
    );
}

#[test]
fn out_of_range_exits_2() {
    let line = check_fails(b"\n[timing]\nrate_hz = 0\n", "timing.rate_hz");
    assert!(
        line.contains(":3:") && line.contains("must be greater than 0"),
        "{line}"
    );
}

#[test]
fn cross_field_rule_exits_2() {
    let line = check_fails(
        b"[timing]\nrate_hz = 30\nobservation_stale_ms = 10\n",
        "timing.observation_stale_ms",
    );
    assert!(line.contains(":3:"), "{line}");
    check_fails(b"[ipc]\ndomain = \"/bad//domain\"\n", "ipc.domain");
    check_fails(b"[sensor]\nwidth = 1024\n", "sensor.width");
}

#[test]
fn not_toml_exits_2() {
    let line = check_fails(b"{\"timing\": {\"rate_hz\": 30}}\n", "not valid TOML");
    assert!(line.contains(":1:"), "{line}");
    check_fails(&[0x89, b'P', b'N', b'G', 0xff, 0x00], "not UTF-8");
}

#[test]
fn missing_file_exits_2() {
    let o = robovln(&["config", "check", "/nonexistent/robovln.toml"]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert_eq!(err.lines().count(), 1);
    assert!(
        err.starts_with("error: /nonexistent/robovln.toml: cannot read"),
        "{err}"
    );
}

#[test]
fn overrides_layer_over_the_file_and_are_checked_too() {
    let paper = repo("configs/paper.toml");
    let o = robovln(&[
        "config",
        "show",
        "--config",
        &paper,
        "--set",
        "timing.rate_hz=60",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let shown: toml::Table = toml::from_str(&stdout(&o)).unwrap();
    assert_eq!(
        shown["timing"]["rate_hz"].as_float(),
        Some(60.0),
        "the flag wins"
    );
    assert_eq!(
        shown["agent"]["d_model"].as_integer(),
        Some(256),
        "the file beats the defaults"
    );
    assert_eq!(
        shown["robot"]["radius_m"].as_float(),
        Some(0.1),
        "the defaults fill the rest"
    );

    let o = robovln(&["config", "check", &paper, "--set", "timing.rate_hz=-1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("--set timing.rate_hz=-1: timing.rate_hz = -1"),
        "{}",
        stderr(&o)
    );
    let o = robovln(&["config", "check", &paper, "--set", "timing.rate"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("KEY=VALUE"));
}

#[test]
fn usage_errors_exit_2_and_help_lists_the_commands() {
    // With no arguments robovln runs the main job (tests/tests/run_lockstep.rs); --help tells
    // a user that, and lists the commands.
    let o = robovln(&["config", "frobnicate"]);
    assert_eq!(o.status.code(), Some(2));
    let o = robovln(&["--help"]);
    assert_eq!(o.status.code(), Some(0));
    let help = stdout(&o);
    assert!(
        help.contains("Usage: robovln") && help.contains("config") && help.contains("run"),
        "{help}"
    );
    assert!(help.contains("With no command at all"), "{help}");
}

#[test]
fn a_closed_pipe_is_not_a_panic() {
    // `robovln config default | head -1`: the reader is gone before the first write.
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let o = std::process::Command::new(robovln_tests::robovln_bin())
        .args(["config", "default"])
        .stdout(writer)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(o.stderr.is_empty(), "{}", stderr(&o));
}
