//! The encoding of the stack's payloads in recordings: ROS 2 CDR, described by `ros2msg`
//! schemas, which Foxglove and the ROS 2 tools decode natively.
//!
//! * [`encode`] / [`decode`]: a payload as little-endian CDR behind the 4-byte encapsulation
//!   header (`00 01 00 00`). Every `f64` is its 8 IEEE-754 bytes, so NaN payloads, ±inf, −0.0
//!   and subnormals come back bit for bit.
//! * [`MessageLayout`]: a payload type's `ros2msg` definition and the place of every scalar
//!   field in its CDR bytes, both derived from the type itself (its serde shape, traced by
//!   `serde-reflection`, and its doc comments, which end with each field's unit, through its
//!   JSON schema). A field added to a payload appears in the recording, its schema and the
//!   replay's comparison without a line of code here.
//!
//! Why CDR: the payloads are fixed-size structs of numbers; CDR lays them out exactly as
//! `#[repr(C)]` does (every primitive aligned to its size), so encoding is a copy, decoding is
//! exact, and the schema is plain text. The measurements behind the choice are in
//! `docs/decisions/recording-encoding.md`.

use std::collections::BTreeMap;

use byteorder::LittleEndian;
use schemars::JsonSchema;
use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_reflection::{ContainerFormat, Format, Named, Samples, Tracer, TracerConfig};

/// Message encoding of the payload channels.
pub const MESSAGE_ENCODING: &str = "cdr";
/// Schema encoding of the payload channels.
pub const SCHEMA_ENCODING: &str = "ros2msg";
/// The ROS 2 package the payloads' message types are named in (`tita_msgs/msg/RobotState`).
pub const PACKAGE: &str = "tita_msgs";
/// Traces of a type at most: more than the variant count of its largest enum.
const MAX_TRACES: usize = 64;
/// CDR encapsulation header: plain CDR, little endian.
const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Why bytes did not decode.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    #[error("shorter than the CDR encapsulation header ({0} bytes)")]
    Short(usize),
    #[error("encapsulation {0:02x?} is not little-endian plain CDR (00 01)")]
    Encapsulation([u8; 2]),
    #[error("CDR body does not decode")]
    Body(#[source] cdr_encoding::Error),
    #[error("{extra} bytes after the message")]
    Trailing { extra: usize },
}

/// Why a type has no message layout.
#[derive(Debug, thiserror::Error)]
pub enum LayoutError {
    #[error("tracing the serde shape of {type_name}: {reason}")]
    Trace { type_name: String, reason: String },
    #[error("{type_name}: {what} has no ros2msg form")]
    Unsupported { type_name: String, what: String },
}

/// Encodes `value` as CDR into `out` (cleared first; its capacity is kept).
pub fn encode<T: Serialize>(value: &T, out: &mut Vec<u8>) -> Result<(), cdr_encoding::Error> {
    out.clear();
    out.extend_from_slice(&CDR_LE);
    cdr_encoding::to_writer::<T, LittleEndian, _>(&mut *out, value)
}

/// Decodes one message of type `T` from `data` (its whole length).
pub fn decode<T: DeserializeOwned>(data: &[u8]) -> Result<T, DecodeError> {
    let (head, body) = data
        .split_first_chunk::<4>()
        .ok_or(DecodeError::Short(data.len()))?;
    if head[..2] != CDR_LE[..2] {
        return Err(DecodeError::Encapsulation([head[0], head[1]]));
    }
    let (value, used) =
        cdr_encoding::from_bytes::<T, LittleEndian>(body).map_err(DecodeError::Body)?;
    // CDR pads only before a field, never after the last: a longer body is another layout.
    if used != body.len() {
        return Err(DecodeError::Trailing {
            extra: body.len() - used,
        });
    }
    Ok(value)
}

/// A scalar field of a message: its path (`arm_q_rad[1]`, `header.seq`), and where its bytes
/// are in the CDR body (after the encapsulation header).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Leaf {
    pub path: String,
    pub offset: usize,
    pub size: usize,
    /// The ros2msg primitive type (`float64`, `uint64`, ...).
    pub ros_type: &'static str,
}

impl Leaf {
    /// The field's value as f64 (integers exactly up to 2^53) from a CDR body.
    pub fn value(&self, body: &[u8]) -> f64 {
        let b = &body[self.offset..self.offset + self.size];
        let mut le = [0u8; 8];
        le[..self.size].copy_from_slice(b);
        match self.ros_type {
            "float64" => f64::from_le_bytes(le),
            "float32" => f64::from(f32::from_le_bytes([le[0], le[1], le[2], le[3]])),
            "int8" | "int16" | "int32" | "int64" => {
                // Sign-extend from the field's width.
                let shift = 64 - 8 * self.size as u32;
                ((i64::from_le_bytes(le) << shift) >> shift) as f64
            }
            _ => u64::from_le_bytes(le) as f64,
        }
    }
}

/// A payload type's `ros2msg` definition and its scalar fields' places in the CDR body.
///
/// Only fixed-size types have leaves (a string has none); [`MessageLayout::leaves`] is empty
/// for a type with a string field.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MessageLayout {
    /// `tita_msgs/msg/<Type>`.
    pub schema_name: String,
    /// The `ros2msg` text: the type's fields with their units as comments, then every nested
    /// type after a separator line (the MCAP `ros2msg` convention).
    pub definition: String,
    /// Every scalar field in CDR order (empty for a type of variable size).
    pub leaves: Vec<Leaf>,
    /// Size of the CDR body of a fixed-size type, bytes.
    pub body_size: Option<usize>,
}

/// What [`MessageLayout::of`] builds a layout from.
struct Shapes {
    registry: BTreeMap<String, ContainerFormat>,
    descriptions: BTreeMap<String, BTreeMap<String, String>>,
}

fn primitive(f: &Format) -> Option<(&'static str, usize)> {
    Some(match f {
        Format::Bool => ("bool", 1),
        Format::I8 => ("int8", 1),
        Format::I16 => ("int16", 2),
        Format::I32 => ("int32", 4),
        Format::I64 => ("int64", 8),
        Format::U8 => ("uint8", 1),
        Format::U16 => ("uint16", 2),
        Format::U32 => ("uint32", 4),
        Format::U64 => ("uint64", 8),
        Format::F32 => ("float32", 4),
        Format::F64 => ("float64", 8),
        _ => return None,
    })
}

impl MessageLayout {
    /// The same layout under another schema name (a type that stands for a standard message,
    /// such as `std_msgs/msg/String`).
    pub fn named(mut self, schema_name: &str) -> Self {
        self.schema_name = schema_name.to_owned();
        self
    }

    /// The layout of `T`, whose doc comments give the field descriptions.
    pub fn of<T>() -> Result<Self, LayoutError>
    where
        T: Serialize + DeserializeOwned + JsonSchema,
    {
        let rust_name = std::any::type_name::<T>()
            .rsplit("::")
            .next()
            .unwrap_or("Message")
            .to_owned();
        let registry = trace::<T>(&[]).or_else(|e| match e {
            // The enums it holds, named by a first trace: trace again until each has shown
            // every variant.
            serde_reflection::Error::MissingVariants(enums) => trace::<T>(&enums),
            e => Err(e),
        });
        // serde-reflection's errors hold its formats, which are not `Send`: kept as text.
        let registry = registry.map_err(|e| LayoutError::Trace {
            type_name: rust_name.clone(),
            reason: e.to_string(),
        })?;
        let mut docs = BTreeMap::new();
        descriptions(&registry, &rust_name, &json_schema::<T>(), &mut docs);
        let shapes = Shapes {
            registry,
            descriptions: docs,
        };
        shapes.layout(&rust_name)
    }
}

/// The JSON schema of `T` with every nested type inlined (no `$ref`): its descriptions are the
/// doc comments, the source of the `ros2msg` comments.
pub fn json_schema<T: JsonSchema>() -> serde_json::Value {
    schemars::generate::SchemaSettings::draft07()
        .with(|s| s.inline_subschemas = true)
        .into_generator()
        .into_root_schema_for::<T>()
        .to_value()
}

/// The serde shapes of `T` and the types it holds, tracing it again while one of `enums` has
/// variants left.
fn trace<T: DeserializeOwned>(
    enums: &[String],
) -> Result<BTreeMap<String, ContainerFormat>, serde_reflection::Error> {
    let mut tracer = Tracer::new(TracerConfig::default());
    let samples = Samples::new();
    for _ in 0..MAX_TRACES {
        tracer.trace_type_once::<T>(&samples)?;
        let mut again = false;
        for e in enums {
            again |= tracer.check_incomplete_enum(e).is_some();
        }
        if !again {
            break;
        }
    }
    tracer.registry()
}

/// Field descriptions (the doc comments) per type name, from `T`'s JSON schema, where nested
/// types are inlined under their parent's field: walked alongside the traced shapes.
fn descriptions(
    registry: &BTreeMap<String, ContainerFormat>,
    type_name: &str,
    schema: &serde_json::Value,
    out: &mut BTreeMap<String, BTreeMap<String, String>>,
) {
    let Some(ContainerFormat::Struct(fields)) = registry.get(type_name) else {
        return;
    };
    let props = schema.get("properties").and_then(|p| p.as_object());
    let mut docs = BTreeMap::new();
    for f in fields {
        let Some(p) = props.and_then(|p| p.get(&f.name)) else {
            continue;
        };
        if let Some(d) = p.get("description").and_then(|d| d.as_str()) {
            docs.insert(
                f.name.clone(),
                d.split_whitespace().collect::<Vec<_>>().join(" "),
            );
        }
        let mut inner = &f.value;
        let mut node = p;
        while let Format::TupleArray { content, .. } = inner {
            inner = content;
            node = node.get("items").unwrap_or(node);
        }
        if let Format::TypeName(n) = inner {
            descriptions(registry, n, node, out);
        }
    }
    out.entry(type_name.to_owned()).or_insert(docs);
}

impl Shapes {
    fn fields(&self, type_name: &str) -> Result<&[Named<Format>], LayoutError> {
        match self.registry.get(type_name) {
            Some(ContainerFormat::Struct(fields)) => Ok(fields),
            other => Err(LayoutError::Unsupported {
                type_name: type_name.to_owned(),
                what: format!("container {other:?}"),
            }),
        }
    }

    fn layout(&self, root: &str) -> Result<MessageLayout, LayoutError> {
        let mut definition = self.definition(root)?;
        let mut nested = Vec::new();
        self.nested_types(root, &mut nested)?;
        for t in &nested {
            definition.push_str(&"=".repeat(80));
            definition.push_str(&format!("\nMSG: {PACKAGE}/{t}\n"));
            definition.push_str(&self.definition(t)?);
        }
        let mut leaves = Vec::new();
        let mut offset = 0usize;
        let fixed = self.leaves(root, "", &mut offset, &mut leaves)?;
        Ok(MessageLayout {
            schema_name: format!("{PACKAGE}/msg/{root}"),
            definition,
            leaves: if fixed { leaves } else { Vec::new() },
            body_size: fixed.then_some(offset),
        })
    }

    fn ros_type(&self, owner: &str, f: &Format) -> Result<String, LayoutError> {
        if let Some((t, _)) = primitive(f) {
            return Ok(t.to_owned());
        }
        match f {
            Format::Str => Ok("string".to_owned()),
            Format::TypeName(n) => match self.registry.get(n) {
                // A C-like enum goes as its variant index (CDR: uint32).
                Some(ContainerFormat::Enum(_)) => Ok("uint32".to_owned()),
                _ => Ok(format!("{PACKAGE}/{n}")),
            },
            Format::TupleArray { content, size } => {
                Ok(format!("{}[{size}]", self.ros_type(owner, content)?))
            }
            other => Err(LayoutError::Unsupported {
                type_name: owner.to_owned(),
                what: format!("field format {other:?}"),
            }),
        }
    }

    fn definition(&self, type_name: &str) -> Result<String, LayoutError> {
        let mut text = String::new();
        let docs = self.descriptions.get(type_name);
        for field in self.fields(type_name)? {
            let t = self.ros_type(type_name, &field.value)?;
            text.push_str(&format!("{t} {}", field.name));
            if let Some(d) = docs.and_then(|d| d.get(&field.name)) {
                text.push_str(&format!("  # {d}"));
            }
            if let Format::TypeName(n) = &field.value {
                if let Some(ContainerFormat::Enum(variants)) = self.registry.get(n) {
                    let names: Vec<String> = variants
                        .iter()
                        .map(|(i, v)| format!("{i} {}", v.name))
                        .collect();
                    text.push_str(&format!(" ({})", names.join(", ")));
                }
            }
            text.push('\n');
        }
        Ok(text)
    }

    fn nested_types(&self, type_name: &str, out: &mut Vec<String>) -> Result<(), LayoutError> {
        for field in self.fields(type_name)? {
            let mut f = &field.value;
            while let Format::TupleArray { content, .. } = f {
                f = content;
            }
            if let Format::TypeName(n) = f {
                if matches!(self.registry.get(n), Some(ContainerFormat::Struct(_)))
                    && !out.contains(n)
                {
                    out.push(n.clone());
                    self.nested_types(n, out)?;
                }
            }
        }
        Ok(())
    }

    /// Appends the scalar leaves of `format` at `path`; `false` if the type has no fixed size.
    fn leaf(
        &self,
        format: &Format,
        path: &str,
        offset: &mut usize,
        out: &mut Vec<Leaf>,
    ) -> Result<bool, LayoutError> {
        if let Some((ros_type, size)) = primitive(format) {
            *offset = offset.div_ceil(size) * size;
            out.push(Leaf {
                path: path.to_owned(),
                offset: *offset,
                size,
                ros_type,
            });
            *offset += size;
            return Ok(true);
        }
        match format {
            Format::TupleArray { content, size } => {
                for i in 0..*size {
                    if !self.leaf(content, &format!("{path}[{i}]"), offset, out)? {
                        return Ok(false);
                    }
                }
                Ok(true)
            }
            Format::TypeName(n) => match self.registry.get(n) {
                Some(ContainerFormat::Enum(_)) => self.leaf(&Format::U32, path, offset, out),
                _ => self.leaves(n, &format!("{path}."), offset, out),
            },
            _ => Ok(false),
        }
    }

    fn leaves(
        &self,
        type_name: &str,
        prefix: &str,
        offset: &mut usize,
        out: &mut Vec<Leaf>,
    ) -> Result<bool, LayoutError> {
        for field in self.fields(type_name)? {
            let path = format!("{prefix}{}", field.name);
            if !self.leaf(&field.value, &path, offset, out)? {
                return Ok(false);
            }
        }
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::msg::{Header, PlannerStatus, RobotState, Task, WholeBodyCommand};

    /// Every payload is `#[repr(C)]` of naturally aligned numbers: its CDR body has its
    /// in-memory size, field for field.
    #[test]
    fn the_cdr_body_of_a_payload_is_its_repr_c_layout() {
        fn check<T: Serialize + DeserializeOwned + JsonSchema>() {
            let l = MessageLayout::of::<T>().expect("layout");
            assert_eq!(
                l.body_size,
                Some(std::mem::size_of::<T>()),
                "{}",
                l.schema_name
            );
        }
        check::<Header>();
        check::<RobotState>();
        check::<WholeBodyCommand>();
        check::<Task>();
        check::<PlannerStatus>();
    }

    /// Each leaf reads back the value it names from the encoded bytes.
    #[test]
    fn leaves_find_their_fields_in_the_bytes() {
        let mut s = RobotState {
            header: Header::new(7, 1_234_567_890),
            time_s: 1.5,
            ..RobotState::default()
        };
        s.leg_q_rad[3] = -0.25;
        s.arm_qd_radps[5] = 2.0;
        s.feedback_age_s[2] = 0.125;
        s.flags = 0b1010;
        let mut buf = Vec::new();
        encode(&s, &mut buf).expect("encodes");
        let body = &buf[4..];
        let l = MessageLayout::of::<RobotState>().expect("layout");
        let value = |path: &str| {
            l.leaves
                .iter()
                .find(|x| x.path == path)
                .unwrap_or_else(|| panic!("no leaf {path}"))
                .value(body)
        };
        assert_eq!(value("header.seq"), 7.0);
        assert_eq!(value("header.stamp_ns"), 1_234_567_890.0);
        assert_eq!(value("time_s"), 1.5);
        assert_eq!(value("leg_q_rad[3]"), -0.25);
        assert_eq!(value("arm_qd_radps[5]"), 2.0);
        assert_eq!(value("feedback_age_s[2]"), 0.125);
        assert_eq!(value("flags"), 10.0);
        assert_eq!(l.leaves.last().map(|x| x.path.as_str()), Some("reserved"));
    }

    #[test]
    fn the_definition_names_types_fields_and_units() {
        let l = MessageLayout::of::<RobotState>().expect("layout");
        assert_eq!(l.schema_name, "tita_msgs/msg/RobotState");
        let first = l.definition.lines().next().expect("a line");
        assert!(first.starts_with("tita_msgs/Header header"), "{first}");
        assert!(
            l.definition
                .contains("float64[8] leg_q_rad  # Leg joint positions"),
            "{}",
            l.definition
        );
        assert!(
            l.definition
                .contains("\nMSG: tita_msgs/Header\nuint64 seq  # "),
            "{}",
            l.definition
        );
        assert!(l.definition.contains("uint32 flags  # "));
        // Every field line carries its unit after the comment mark.
        for line in l.definition.lines().filter(|l| !l.starts_with(['=', 'M'])) {
            assert!(line.contains("  # "), "no description: {line}");
        }
    }

    #[test]
    fn special_values_come_back_bit_for_bit() {
        let values = [
            f64::NAN,
            -f64::NAN,
            f64::from_bits(0x7ff8_dead_beef_0001),
            f64::INFINITY,
            f64::NEG_INFINITY,
            -0.0,
            f64::MIN_POSITIVE / 4.0,
            -5e-324,
        ];
        let mut c = WholeBodyCommand::default();
        c.qdd[..values.len().min(7)].copy_from_slice(&values[..7]);
        c.forward_speed_mps = values[7];
        let mut buf = Vec::new();
        encode(&c, &mut buf).expect("encodes");
        let back: WholeBodyCommand = decode(&buf).expect("decodes");
        let bits = |c: &WholeBodyCommand| {
            let mut v: Vec<u64> = c.qdd.iter().map(|x| x.to_bits()).collect();
            v.push(c.forward_speed_mps.to_bits());
            v
        };
        assert_eq!(bits(&back), bits(&c));
    }

    #[test]
    fn other_bytes_are_refused_with_a_reason() {
        assert!(matches!(decode::<Task>(b"{}"), Err(DecodeError::Short(2))));
        assert!(matches!(
            decode::<Task>(b"{\"header\":1}"),
            Err(DecodeError::Encapsulation(_))
        ));
        let mut buf = Vec::new();
        encode(&Task::default(), &mut buf).expect("encodes");
        buf.extend_from_slice(&[0; 8]);
        assert!(matches!(
            decode::<Task>(&buf),
            Err(DecodeError::Trailing { extra: 8 })
        ));
    }
}
