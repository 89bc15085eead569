//! The DDS participant, node, topics and QoS of the base's interface.
//!
//! QoS choices, so that either side matches whatever QoS the other side offers:
//! * the command and the feedback are **published reliable** (a reliable writer matches both
//!   reliable and best-effort readers), keep-last 1, volatile; a full send window never blocks
//!   the publishing thread (`WhenFull::Fail`: the sample is dropped and counted);
//! * every subscription is **best effort**, keep-last, volatile: it matches any writer. Only the
//!   newest sample of each stream is used.

use std::net::{IpAddr, Ipv4Addr};
use std::time::Duration;

use crate::error::LinkError;
use crate::settings::LinkSettings;
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{Context, MessageTypeName, Name, Node, NodeName, NodeOptions, QosProfile};

/// Reliable, keep-last 1, volatile, never blocking on a full window.
pub fn publisher_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Fail)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1 })
}

/// Best effort, keep-last 8, volatile: matches any writer.
pub fn subscription_qos() -> QosProfile {
    QosProfile::subscription_default()
        .reliability_best_effort()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 8 })
}

/// The fully qualified ROS name of `topic` under `namespace` (`/tita/joint_states`).
pub fn ros_topic_name(namespace: &str, topic: &str) -> String {
    if namespace.is_empty() {
        format!("/{topic}")
    } else {
        format!("/{namespace}/{topic}")
    }
}

/// An open DDS participant with one ROS node on it.
pub struct Participant {
    pub node: Node,
    // Keeps the DDS participant alive as long as the node.
    _context: Context,
}

impl Participant {
    /// Joins the configured domain as node `node_name` (under the configured namespace);
    /// loopback-only restricts discovery and traffic to 127.0.0.1.
    pub fn open(link: &LinkSettings, node_name: &str) -> Result<Self, LinkError> {
        Self::join(
            link.domain_id,
            &link.namespace,
            link.loopback_only,
            node_name,
        )
    }

    /// Joins DDS domain `domain_id` as node `node_name` under `namespace` (no slashes; empty
    /// for the root); `loopback_only` restricts discovery and traffic to 127.0.0.1.
    pub fn join(
        domain_id: u16,
        namespace: &str,
        loopback_only: bool,
        node_name: &str,
    ) -> Result<Self, LinkError> {
        let mut builder = DomainParticipantBuilder::new(domain_id);
        if loopback_only {
            builder = builder
                .with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)])
                .same_host_loopback(true);
        }
        let dp = builder.build().map_err(|e| LinkError::Dds {
            what: "create the DDS participant",
            reason: e.to_string(),
        })?;
        let context = Context::from_domain_participant(dp).map_err(|e| LinkError::Dds {
            what: "create the ROS 2 context",
            reason: e.to_string(),
        })?;
        let ns = format!("/{namespace}");
        let name = NodeName::new(&ns, node_name).map_err(|e| LinkError::Name {
            name: format!("{ns}/{node_name}"),
            reason: format!("{e:?}"),
        })?;
        let node = context
            .new_node(
                name,
                NodeOptions::new()
                    .enable_rosout(false)
                    .start_parameter_services(false),
            )
            .map_err(|e| LinkError::Dds {
                what: "create the ROS 2 node",
                reason: format!("{e:?}"),
            })?;
        Ok(Self {
            node,
            _context: context,
        })
    }

    /// The topic `topic` (relative to the namespace) of message type `ty`.
    pub fn topic(
        &mut self,
        link: &LinkSettings,
        topic: &str,
        ty: (&str, &str),
        qos: &QosProfile,
    ) -> Result<ros2_client::dds::rustdds::Topic, LinkError> {
        self.topic_in(&link.namespace, topic, ty, qos)
    }

    /// The topic `topic` under `namespace` (empty: at the root) of message type `ty`.
    pub fn topic_in(
        &mut self,
        namespace: &str,
        topic: &str,
        ty: (&str, &str),
        qos: &QosProfile,
    ) -> Result<ros2_client::dds::rustdds::Topic, LinkError> {
        let full = ros_topic_name(namespace, topic);
        let name = Name::parse(&full).map_err(|e| LinkError::Name {
            name: full.clone(),
            reason: format!("{e:?}"),
        })?;
        self.node
            .create_topic(&name, MessageTypeName::new(ty.0, ty.1), qos)
            .map_err(|e| LinkError::Dds {
                what: "create a topic",
                reason: format!("{full}: {e}"),
            })
    }
}

/// The instant `period` after `deadline`, or `now + period` if the loop fell more than a period
/// behind (no burst of catch-up publications).
pub fn next_deadline(
    deadline: std::time::Instant,
    period: Duration,
    now: std::time::Instant,
) -> std::time::Instant {
    let next = deadline + period;
    if next + period < now {
        now + period
    } else {
        next
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topic_names_under_a_namespace() {
        assert_eq!(
            ros_topic_name("tita", "command/user/command"),
            "/tita/command/user/command"
        );
        assert_eq!(ros_topic_name("", "joint_states"), "/joint_states");
    }

    #[test]
    fn deadlines_advance_without_bursts() {
        let t0 = std::time::Instant::now();
        let p = Duration::from_millis(10);
        assert_eq!(next_deadline(t0, p, t0), t0 + p);
        // Woken 5 ms late: keeps the grid.
        assert_eq!(next_deadline(t0, p, t0 + Duration::from_millis(5)), t0 + p);
        // 50 ms behind: restarts from now.
        let late = t0 + Duration::from_millis(50);
        assert_eq!(next_deadline(t0, p, late), late + p);
    }
}
