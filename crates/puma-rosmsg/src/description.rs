//! A message type as ROS 2 defines it: its `.msg` text, from which both its REP-2016 type hash
//! (RIHS01) and its `ros2msg` schema (what rosbag2 writes into MCAP files) are derived, so the
//! two cannot disagree.
//!
//! REP-2016 ("ROS 2 Interface Type Descriptions", <https://ros.org/reps/rep-2016.html>): the
//! hash is SHA-256 over the JSON of `type_description_interfaces/msg/TypeDescription` (the
//! type's fields, then every type it refers to, directly or not, sorted by name, without
//! default values); [`hiroz_schema::calculate_hash`] does the hashing, this module builds the
//! description from the `.msg` text as `rosidl_generator_type_description` does.

use hiroz_schema::{
    FieldDescription, FieldTypeDescription, TypeDescription, TypeDescriptionMsg, TypeId,
};

use crate::RosMsgError;

/// One message type: its canonical name, its `.msg` definition and the message types its
/// fields name.
#[derive(Debug)]
pub struct MessageType {
    /// Canonical name, `package/msg/Name`.
    pub name: &'static str,
    /// The `.msg` definition as the package ships it (comments left out).
    pub definition: &'static str,
    /// The message types its fields name directly.
    pub depends: &'static [&'static MessageType],
}

/// A field's type as a `.msg` line spells it.
#[derive(Debug, Clone, PartialEq, Eq)]
struct FieldType {
    /// A primitive's type id, or [`TypeId::NESTED_TYPE`].
    base_id: u8,
    /// The nested type's canonical name (empty for primitives).
    nested: String,
    /// `[N]`, `[<=N]`, `[]` or none.
    array: ArrayKind,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ArrayKind {
    Single,
    Fixed(u64),
    Bounded(u64),
    Unbounded,
}

/// The offsets `type_description_interfaces/msg/FieldType` adds to a base type id for its
/// array forms (`FieldType.msg`: arrays 49-, bounded sequences 97-, unbounded 145-).
const ARRAY_OFFSET: u8 = 48;
const BOUNDED_SEQUENCE_OFFSET: u8 = 96;
const UNBOUNDED_SEQUENCE_OFFSET: u8 = 144;

impl MessageType {
    /// The package (`sensor_msgs`).
    pub fn package(&self) -> &'static str {
        self.name.split('/').next().unwrap_or(self.name)
    }

    /// The short name (`JointState`).
    pub fn short_name(&self) -> &'static str {
        self.name.rsplit('/').next().unwrap_or(self.name)
    }

    /// The DDS form rmw_zenoh puts in key expressions: `sensor_msgs::msg::dds_::JointState_`.
    pub fn dds_name(&self) -> String {
        format!("{}::msg::dds_::{}_", self.package(), self.short_name())
    }

    /// Every type this one refers to, directly or not, each once, sorted by name.
    pub fn referenced(&self) -> Vec<&'static MessageType> {
        let mut all: Vec<&'static MessageType> = Vec::new();
        let mut stack: Vec<&'static MessageType> = self.depends.to_vec();
        while let Some(t) = stack.pop() {
            if !all.iter().any(|a| a.name == t.name) {
                all.push(t);
                stack.extend(t.depends.iter().copied());
            }
        }
        all.sort_by_key(|t| t.name);
        all
    }

    /// The type description REP-2016 hashes: this type's fields, then the referenced types'.
    pub fn type_description(&self) -> Result<TypeDescriptionMsg, RosMsgError> {
        Ok(TypeDescriptionMsg {
            type_description: self.individual_description()?,
            referenced_type_descriptions: self
                .referenced()
                .iter()
                .map(|t| t.individual_description())
                .collect::<Result<_, _>>()?,
        })
    }

    /// `RIHS01_<64 hex>`, the type hash rmw_zenoh puts in key expressions and liveliness
    /// tokens (ROS 2 Iron and later: Jazzy, Kilted, Rolling).
    pub fn type_hash(&self) -> Result<String, RosMsgError> {
        Ok(hiroz_schema::calculate_hash(&self.type_description()?).to_rihs_string())
    }

    /// The `ros2msg` schema rosbag2 writes into an MCAP file: this definition, then each
    /// referenced type's after a line of 80 `=` and `MSG: package/Name`.
    pub fn ros2msg_schema(&self) -> String {
        let mut text = self.definition.trim_end().to_string();
        text.push('\n');
        for t in self.referenced() {
            text.push_str(&"=".repeat(80));
            text.push_str(&format!("\nMSG: {}/{}\n", t.package(), t.short_name()));
            text.push_str(t.definition.trim_end());
            text.push('\n');
        }
        text
    }

    fn individual_description(&self) -> Result<TypeDescription, RosMsgError> {
        let mut fields = Vec::new();
        for (line_no, line) in self.definition.lines().enumerate() {
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let at = |what: String| RosMsgError::Definition {
                type_name: self.name,
                line: line_no + 1,
                what,
            };
            let mut words = line.split_whitespace();
            let (Some(type_text), Some(name)) = (words.next(), words.next()) else {
                return Err(at(format!("{line:?}: expected `type name`")));
            };
            if name.contains('=') || words.clone().next().is_some_and(|w| w.starts_with('=')) {
                return Err(at(format!("{line:?}: constants are not supported")));
            }
            let field_type = self.field_type(type_text).map_err(at)?;
            if field_type.base_id == TypeId::NESTED_TYPE
                && !self.depends.iter().any(|d| d.name == field_type.nested)
            {
                return Err(at(format!(
                    "{} is not among the type's dependencies",
                    field_type.nested
                )));
            }
            fields.push(FieldDescription {
                name: name.to_string(),
                field_type: field_type.description(),
                default_value: String::new(),
            });
        }
        Ok(TypeDescription {
            type_name: self.name.to_string(),
            fields,
        })
    }

    /// Parses `float64[]`, `string`, `Header`, `geometry_msgs/Vector3[3]`, ...
    fn field_type(&self, text: &str) -> Result<FieldType, String> {
        let (base, array) = match text.find('[') {
            None => (text, ArrayKind::Single),
            Some(open) => {
                let inner = text[open + 1..]
                    .strip_suffix(']')
                    .ok_or_else(|| format!("{text:?}: unclosed ["))?;
                let array = if inner.is_empty() {
                    ArrayKind::Unbounded
                } else if let Some(n) = inner.strip_prefix("<=") {
                    ArrayKind::Bounded(n.parse().map_err(|_| format!("{text:?}: bad bound"))?)
                } else {
                    ArrayKind::Fixed(inner.parse().map_err(|_| format!("{text:?}: bad size"))?)
                };
                (&text[..open], array)
            }
        };
        let primitive = match base {
            "bool" => Some(TypeId::BOOL),
            "byte" => Some(TypeId::BYTE),
            "int8" => Some(TypeId::INT8),
            "uint8" => Some(TypeId::UINT8),
            "int16" => Some(TypeId::INT16),
            "uint16" => Some(TypeId::UINT16),
            "int32" => Some(TypeId::INT32),
            "uint32" => Some(TypeId::UINT32),
            "int64" => Some(TypeId::INT64),
            "uint64" => Some(TypeId::UINT64),
            "float32" => Some(TypeId::FLOAT32),
            "float64" => Some(TypeId::FLOAT64),
            "string" => Some(TypeId::STRING),
            "wstring" => Some(TypeId::WSTRING),
            _ => None,
        };
        if let Some(id) = primitive {
            return Ok(FieldType {
                base_id: id,
                nested: String::new(),
                array,
            });
        }
        if base.contains('<') || base == "char" {
            return Err(format!("{base:?}: type not supported here"));
        }
        // `Header` alone is std_msgs' (the .msg convention); a bare name is this package's.
        let nested = match base.split_once('/') {
            Some((package, name)) => format!("{package}/msg/{name}"),
            None if base == "Header" => "std_msgs/msg/Header".to_string(),
            None => format!("{}/msg/{base}", self.package()),
        };
        Ok(FieldType {
            base_id: TypeId::NESTED_TYPE,
            nested,
            array,
        })
    }
}

impl FieldType {
    fn description(&self) -> FieldTypeDescription {
        let (offset, capacity) = match self.array {
            ArrayKind::Single => (0, 0),
            ArrayKind::Fixed(n) => (ARRAY_OFFSET, n),
            ArrayKind::Bounded(n) => (BOUNDED_SEQUENCE_OFFSET, n),
            ArrayKind::Unbounded => (UNBOUNDED_SEQUENCE_OFFSET, 0),
        };
        FieldTypeDescription {
            type_id: self.base_id + offset,
            capacity,
            string_capacity: 0,
            nested_type_name: self.nested.clone(),
        }
    }
}
