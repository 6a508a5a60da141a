use std::fmt;

use sha2::{Digest, Sha256};

use crate::Config;

/// SHA-256 of the effective config in canonical form: every key, in declaration order, as this
/// crate serialises it. Two files that differ only in comments, layout, key order or keys left at
/// their defaults hash the same.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ConfigHash(pub [u8; 32]);

impl fmt::Display for ConfigHash {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.iter().try_for_each(|b| write!(f, "{b:02x}"))
    }
}

impl Config {
    /// The full effective config as TOML, every key written out; what [`Config::hash`] digests
    /// and what records store beside the hash.
    pub fn to_canonical_toml(&self) -> String {
        toml::to_string(self)
            .expect("a Config always serialises: its paths came from TOML text and are UTF-8")
    }

    /// The stable hash of the effective config.
    pub fn hash(&self) -> ConfigHash {
        ConfigHash(Sha256::digest(self.to_canonical_toml().as_bytes()).into())
    }
}
