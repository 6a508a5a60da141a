//! Helpers for robovln's end-to-end tests, which drive the real `robovln` binary as separate
//! processes.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// The `robovln` binary of this build profile, built (or brought up to date) once per test
/// binary, so a test never runs a stale executable.
pub fn robovln_bin() -> PathBuf {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| {
        // Test executables live in target/<profile>/deps/; the binary sits in target/<profile>/.
        let exe = std::env::current_exe().expect("the test knows its own path");
        let profile_dir = exe
            .parent()
            .and_then(|deps| deps.parent())
            .expect("test executables live in target/<profile>/deps");
        let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
        let mut build = Command::new(cargo);
        // The whole workspace's feature resolution, as `cargo build` at the root (and the
        // suite's release build) has it: `-p robovln-runtime` alone resolves robovln-policy
        // without its default features, a different build of it and of the runtime, and cost
        // the suite about a minute of recompiling on a cold machine.
        build.args(["build", "--quiet", "--workspace", "--bin", "robovln"]);
        if profile_dir.file_name().is_some_and(|n| n == "release") {
            build.arg("--release");
        }
        let status = build.status().expect("cargo runs");
        assert!(status.success(), "building the robovln binary failed");
        profile_dir.join("robovln")
    })
    .clone()
}

/// Runs `robovln` with `args` and returns what it printed and its exit status.
pub fn robovln(args: &[&str]) -> Output {
    Command::new(robovln_bin())
        .args(args)
        .output()
        .expect("the robovln binary starts")
}

/// `robovln collect` of the first `episodes` of each of train and val_seen of the small
/// benchmark into `out` (unless `extra` names the splits).
pub fn collect_demos(out: &Path, episodes: usize, extra: &[&str]) -> Output {
    let data = small_benchmark().display().to_string();
    let episodes = episodes.to_string();
    let mut args = vec![
        "collect",
        "--data",
        &data,
        "--out",
        out.to_str().expect("a UTF-8 path"),
        "--episodes",
        &episodes,
    ];
    args.extend_from_slice(extra);
    robovln(&args)
}

/// Checks that `o` exited 2, bad input, with every one of `words` in what it printed to stderr.
pub fn assert_refused(o: &Output, words: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(words.iter().all(|w| err.contains(w)), "{words:?}: {err}");
}

/// Replays the lockstep `record` through a fresh controller and checks that it gave all
/// `commands` recorded commands again, bit for bit.
pub fn assert_replays_bit_for_bit(record: &Path, commands: u64) {
    let r = robovln(&["replay", &record.to_string_lossy()]);
    assert!(
        r.status.success(),
        "{}: {}",
        record.display(),
        String::from_utf8_lossy(&r.stderr)
    );
    let said = String::from_utf8_lossy(&r.stdout);
    assert!(
        said.contains(&format!(
            "{commands} commands replayed, every one bit-identical"
        )),
        "{said}"
    );
}

/// Copies the files of the flat directory `from` into `to`, which is made if missing: a
/// weights or demonstrations directory a test may then change without touching the original.
pub fn copy_files(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap_or_else(|e| panic!("{}: {e}", to.display()));
    let entries = std::fs::read_dir(from).unwrap_or_else(|e| panic!("{}: {e}", from.display()));
    for f in entries {
        let f = f.expect("a directory entry").path();
        let name = f.file_name().expect("a file name");
        std::fs::copy(&f, to.join(name)).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
    }
}

/// The repository's default `run.assets_dir`, where `scripts/test` fetches the optional assets
/// before the tests run. Tests run in their crate's directory, so commands that read assets
/// are given it with `--set run.assets_dir=…`.
pub fn assets_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.robovln/assets")
}

/// The Sweet Home 3D example homes as `robovln assets fetch` unpacks them into
/// [`assets_dir`].
pub fn sweethome3d_homes() -> Vec<PathBuf> {
    let dir = assets_dir()
        .join("sweethome3d")
        .join(robovln_sim::scene::sh3d::EXAMPLES_DIR);
    let mut homes: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| {
            panic!(
                "{}: {e}; fetch the homes with `robovln assets fetch` (scripts/test does)",
                dir.display()
            )
        })
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "xml"))
        .collect();
    homes.sort();
    homes
}

/// A small benchmark of three procedural scenes (6 val_unseen episodes each), built once per
/// test binary into a temporary directory.
pub fn small_benchmark() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DIR.get_or_init(|| {
        let tmp = tempfile::tempdir().expect("a temporary directory");
        let out = tmp.path().join("benchmark");
        let run = robovln(&[
            "dataset",
            "build",
            "--out",
            out.to_str().expect("a UTF-8 temporary path"),
            "--procedural",
            "3",
            "--set",
            "run.assets_dir=/nonexistent",
            "--set",
            "dataset.train_per_scene=2",
            "--set",
            "dataset.val_seen_per_scene=1",
            "--set",
            "dataset.val_unseen_per_scene=6",
        ]);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        (tmp, out)
    })
    .1
}
