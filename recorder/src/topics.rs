//! The channels of a recording or a live view, their schemas and metadata.
//!
//! One CDR channel per service, named after it (`/robot_state`, `/command`,
//! `/planner_status`, `/task`), whose `ros2msg` schema is derived from the payload type
//! ([`crate::cdr::MessageLayout`]): its comments are the payloads' doc comments, which end with
//! the field's unit. The 3-D view adds `/robot_description` (the URDF text as a
//! `std_msgs/msg/String`), `/tf` (`foxglove.FrameTransforms`) and `/markers`
//! (`foxglove.SceneUpdate`); `/recorder/gap` holds sequence gaps as events.

use std::collections::BTreeMap;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use shared_types::msg::{PlannerStatus, RobotState, Task, WholeBodyCommand};
use shared_types::service::Service;
use shared_types::PROTOCOL_VERSION;

use crate::cdr::{json_schema, LayoutError, MessageLayout};

/// Topic of [`RobotState`].
pub const ROBOT_STATE: &str = "/robot_state";
/// Topic of [`WholeBodyCommand`].
pub const COMMAND: &str = "/command";
/// Topic of [`PlannerStatus`].
pub const PLANNER_STATUS: &str = "/planner_status";
/// Topic of [`Task`].
pub const TASK: &str = "/task";
/// Topic of sequence gaps and publisher restarts ([`crate::sequence::SequenceEvent`]).
pub const GAP: &str = "/recorder/gap";
/// Topic of the URDF text ([`RobotDescription`]), once at the start.
pub const ROBOT_DESCRIPTION: &str = "/robot_description";
/// Topic of the link frames (`foxglove.FrameTransforms`).
pub const TRANSFORMS: &str = "/tf";
/// Topic of the EE markers (`foxglove.SceneUpdate`).
pub const MARKERS: &str = "/markers";

/// Message encoding of the channels of recordings made before CDR (protocol 3 and older): a
/// reader names it when it refuses such a file.
pub const JSON_ENCODING: &str = "json";

/// Name of the metadata record holding the per-service sequence counts, written at the end.
pub const SUMMARY_METADATA: &str = "tita.recording";
/// Name of the metadata record holding the configuration overlay of the recorded run (keys
/// `origin`, the file it came from, and `overlay_toml`, its text; empty: the defaults), written
/// at the start.
pub const CONFIG_METADATA: &str = "tita.config";

/// Schema name of [`RobotDescription`]: a ROS 2 `std_msgs/msg/String`, which Foxglove's URDF
/// layer reads from a topic.
pub const ROBOT_DESCRIPTION_SCHEMA: &str = "std_msgs/msg/String";

/// The URDF text, as a ROS 2 `std_msgs/msg/String` (same field, same encoding).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RobotDescription {
    /// URDF XML text of the robot, dimensionless.
    pub data: String,
}

/// The topic of a service.
pub fn topic(service: Service) -> &'static str {
    match service {
        Service::RobotState => ROBOT_STATE,
        Service::Command => COMMAND,
        Service::PlannerStatus => PLANNER_STATUS,
        Service::Task => TASK,
    }
}

/// The service of a topic, if it is one of the services' topics.
pub fn service_of_topic(topic: &str) -> Option<Service> {
    Service::ALL.into_iter().find(|s| self::topic(*s) == topic)
}

/// The CDR layout (schema name `tita_msgs/msg/<Type>`, `ros2msg` definition, fields) of a
/// service's payload.
pub fn service_layout(service: Service) -> Result<MessageLayout, LayoutError> {
    match service {
        Service::RobotState => MessageLayout::of::<RobotState>(),
        Service::Command => MessageLayout::of::<WholeBodyCommand>(),
        Service::PlannerStatus => MessageLayout::of::<PlannerStatus>(),
        Service::Task => MessageLayout::of::<Task>(),
    }
}

/// The JSON schema of a service's payload.
pub fn service_schema(service: Service) -> serde_json::Value {
    match service {
        Service::RobotState => json_schema::<RobotState>(),
        Service::Command => json_schema::<WholeBodyCommand>(),
        Service::PlannerStatus => json_schema::<PlannerStatus>(),
        Service::Task => json_schema::<Task>(),
    }
}

/// Metadata of every channel: the protocol version and the domain; for a service's channel
/// also the iceoryx2 service name it was recorded from.
pub fn channel_metadata(domain: &str, service: Option<Service>) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    m.insert("protocol_version".to_owned(), PROTOCOL_VERSION.to_string());
    m.insert("domain".to_owned(), domain.to_owned());
    if let Some(s) = service {
        m.insert("service".to_owned(), s.name(domain));
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Units a field description may end with.
    const UNITS: [&str; 14] = [
        "m",
        "N m",
        "m/s",
        "m/s²",
        "rad",
        "rad/s",
        "rad/s²",
        "s",
        "ns",
        "count",
        "dimensionless",
        "bit set",
        "enum",
        "m and rad",
    ];

    fn ends_with_unit(desc: &str) -> bool {
        let body = desc.trim().trim_end_matches('.');
        UNITS
            .iter()
            .chain(["m/s and rad/s", "m/s² and rad/s²"].iter())
            .any(|u| body.ends_with(&format!(", {u}")))
    }

    /// Walks every property of an object schema (nested objects too) and collects the paths
    /// of those whose description does not end with a unit.
    fn missing_units(schema: &serde_json::Value, path: &str, out: &mut Vec<String>) {
        let Some(props) = schema.get("properties").and_then(|p| p.as_object()) else {
            return;
        };
        for (name, p) in props {
            let here = format!("{path}.{name}");
            match p.get("description").and_then(|d| d.as_str()) {
                Some(d) if ends_with_unit(d) => {}
                other => out.push(format!("{here}: {other:?}")),
            }
            missing_units(p, &here, out);
        }
    }

    #[test]
    fn every_field_has_a_unit() {
        for service in Service::ALL {
            let schema = service_schema(service);
            let props = schema["properties"].as_object().expect("properties");
            assert!(props.len() >= 6, "{service:?}: {schema}");
            let mut missing = Vec::new();
            missing_units(&schema, topic(service), &mut missing);
            assert!(missing.is_empty(), "without unit: {missing:#?}");
            // Nested types are inlined.
            assert!(!schema.to_string().contains("$ref"), "{schema}");
            assert_eq!(
                schema["properties"]["header"]["properties"]["stamp_ns"]["type"],
                "integer"
            );
        }
    }

    #[test]
    fn every_field_of_the_struct_is_in_the_schema() {
        // Serialized field names and schema property names are the same set.
        let value = serde_json::to_value(RobotState::default()).expect("json");
        let schema = service_schema(Service::RobotState);
        let fields: Vec<&String> = value.as_object().expect("object").keys().collect();
        let props: Vec<&String> = schema["properties"]
            .as_object()
            .expect("properties")
            .keys()
            .collect();
        assert_eq!(fields, props);
    }

    #[test]
    fn topics_map_back_to_services() {
        for s in Service::ALL {
            assert_eq!(service_of_topic(topic(s)), Some(s));
        }
        assert_eq!(service_of_topic(TRANSFORMS), None);
        let m = channel_metadata("lab", Some(Service::Command));
        assert_eq!(m["service"], "lab/command");
        assert_eq!(m["protocol_version"], PROTOCOL_VERSION.to_string());
    }
}
