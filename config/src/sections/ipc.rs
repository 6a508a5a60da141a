use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::capacity::DOMAIN_MAX_LEN;
use crate::validate::{Rule, ensure, within_int};

/// Shared-memory publish-subscribe between the roles (iceoryx2). Every process of a run must
/// use the same values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct IpcConfig {
    /// Prefix of every service name, so runs under different domains never cross-talk:
    /// segments of letters, digits, `-` and `_`, joined by `/` [name].
    pub domain: String,
    /// Samples a subscriber keeps on the control path; the oldest is dropped when full
    /// (latest-value semantics) [samples].
    pub subscriber_buffer: u32,
    /// Samples a subscriber keeps on the recorder's side, where nothing may be lost [samples].
    pub recorder_buffer: u32,
    /// Most subscribers per service (controller, reasoner, recorder, tools) [ports].
    pub max_subscribers: u32,
    /// Most processes attached to the domain at once [nodes].
    pub max_nodes: u32,
}

impl Default for IpcConfig {
    fn default() -> Self {
        Self {
            domain: "robovln".into(),
            subscriber_buffer: 2,
            recorder_buffer: 256,
            max_subscribers: 8,
            max_nodes: 16,
        }
    }
}

impl IpcConfig {
    pub(crate) fn validate(&self) -> Rule {
        ensure(
            is_service_prefix(&self.domain),
            "ipc.domain",
            format_args!("{:?}", self.domain),
            format_args!(
                "must be 1 to {DOMAIN_MAX_LEN} bytes of segments made of letters, digits, '-' and \
                 '_', joined by '/'"
            ),
        )?;
        within_int("ipc.subscriber_buffer", self.subscriber_buffer, 1, 1024)?;
        within_int("ipc.recorder_buffer", self.recorder_buffer, 1, 65_536)?;
        within_int("ipc.max_subscribers", self.max_subscribers, 1, 256)?;
        within_int("ipc.max_nodes", self.max_nodes, 4, 1024)
    }
}

/// A service-name prefix that is also a safe file name component once iceoryx2 maps it to
/// shared-memory segments: no empty segment, no leading or trailing separator.
fn is_service_prefix(domain: &str) -> bool {
    domain.len() <= DOMAIN_MAX_LEN
        && domain.split('/').all(|segment| {
            !segment.is_empty()
                && segment
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_'))
        })
}
