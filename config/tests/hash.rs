//! The config hash depends on the effective values only.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use robovln_config::Config;

fn hash_of(text: &str) -> String {
    Config::from_toml(text, "test.toml")
        .unwrap()
        .hash()
        .to_string()
}

#[test]
fn hash_is_hex_sha256_and_repeatable() {
    let h = Config::default().hash().to_string();
    assert_eq!(h.len(), 64);
    assert!(h.bytes().all(|b| b.is_ascii_hexdigit()));
    assert_eq!(h, Config::default().hash().to_string());
}

#[test]
fn layout_comments_order_and_explicit_defaults_do_not_change_the_hash() {
    let a = hash_of("[timing]\nrate_hz = 60\nspin_us = 10\n[run]\nepisodes = 4\n");
    let b = hash_of(
        "# a comment\n[run]\nepisodes   =   4 # four\nseed = 0\n\n[timing]\nspin_us = 10\n\
         rate_hz = 60.0\n",
    );
    assert_eq!(a, b);
    assert_eq!(hash_of(""), hash_of(robovln_config::DEFAULT_TOML));
}

#[test]
fn any_changed_value_changes_the_hash() {
    let base = hash_of("");
    for text in [
        "[timing]\nrate_hz = 31\n",
        "[run]\nseed = 1\n",
        "[ipc]\ndomain = \"other\"\n",
        "[timing.budget]\nwake_warn_us = 999\n",
        "[timing]\ncpu_affinity = [1]\n",
    ] {
        assert_ne!(hash_of(text), base, "{text}");
    }
}

#[test]
fn canonical_toml_round_trips() {
    let c = Config::from_toml(
        "[sensor]\nwidth = 128\n[timing]\ncpu_affinity = [0, 1]\n",
        "t",
    )
    .unwrap();
    let again = Config::from_toml(&c.to_canonical_toml(), "canonical").unwrap();
    assert_eq!(again, c);
    assert_eq!(again.hash(), c.hash());
}
