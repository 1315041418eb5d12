//! `.msg` interface definitions, read the way ROS 2 Jazzy reads them, for two things that
//! must match Jazzy byte for byte:
//!
//! * the `ros2msg` schema text rosbag2 stores with each topic of a bag: the type's own `.msg`
//!   text, then each type it depends on, depth first, once, after a line of 80 `=` and a
//!   `MSG: pkg/Type` line (rosbag2_cpp `LocalMessageDefinitionSource`);
//! * the RIHS01 type hash (REP 2016) that Jazzy advertises per topic and rosbag2 records:
//!   SHA-256 of the JSON type description of the fields (comments, constants and default
//!   values excluded), the type's own and those of every type it references, sorted by name
//!   (`rosidl_generator_type_description`).
//!
//! The `.msg` texts come from a lookup `(package, Type) -> text`, e.g. [`super::msg_text`].
//!
//! ```
//! use edge_servo::ros::{msg_text, msgdef};
//! let lookup = |pkg: &str, ty: &str| msg_text(pkg, ty).map(str::to_owned);
//! let hash = msgdef::type_description("std_msgs/msg/Header", &lookup).unwrap().rihs01();
//! assert_eq!(hash, "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01");
//! let schema = msgdef::ros2msg_schema("std_msgs/msg/Header", &lookup).unwrap();
//! assert!(schema.contains("\n================================================================================\nMSG: builtin_interfaces/Time\n"));
//! ```

use std::collections::{BTreeMap, BTreeSet, HashSet};
use std::sync::OnceLock;

use regex::Regex;
use sha2::{Digest, Sha256};

/// A lookup of `.msg` texts: `(package, Type)` to the exact bytes of `<package>/msg/<Type>.msg`.
pub type MsgLookup<'a> = dyn Fn(&str, &str) -> Option<String> + 'a;

/// Deepest nesting of message definitions rosbag2 follows.
const MAX_DEPTH: usize = 50;

/// The primitive type names of `.msg` files (rosbag2's list of non-dependencies).
const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string",
];

/// A `.msg` definition that cannot be read, or a type without one.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MsgDefError {
    /// A type name not of the form `pkg/Type`, `pkg/msg/Type` or `pkg/srv/Type`; holds it.
    #[error("type name `{0}` is not of the form pkg/Type or pkg/msg/Type")]
    TypeName(String),
    /// The lookup has no `.msg` text for the type; holds its name.
    #[error("no .msg definition of `{0}` is known")]
    Unknown(String),
    /// A line of a `.msg` text that is not a comment, constant or field.
    #[error("{type_name}.msg line {line}: {reason}")]
    Syntax {
        /// `pkg/msg/Type` whose text it is.
        type_name: String,
        /// Line number, from 1.
        line: usize,
        /// What is wrong with the line.
        reason: String,
    },
    /// Definitions nest deeper than rosbag2 follows (e.g. a cycle); holds the type being read.
    #[error("`{0}`: message definitions nest deeper than {MAX_DEPTH} levels")]
    TooDeep(String),
}

/// Field type ids of `type_description_interfaces/msg/FieldType`.
mod type_id {
    pub const NESTED_TYPE: u8 = 1;
    pub const INT8: u8 = 2;
    pub const UINT8: u8 = 3;
    pub const INT16: u8 = 4;
    pub const UINT16: u8 = 5;
    pub const INT32: u8 = 6;
    pub const UINT32: u8 = 7;
    pub const INT64: u8 = 8;
    pub const UINT64: u8 = 9;
    pub const FLOAT: u8 = 10;
    pub const DOUBLE: u8 = 11;
    pub const BOOLEAN: u8 = 15;
    pub const BYTE: u8 = 16;
    pub const STRING: u8 = 17;
    pub const WSTRING: u8 = 18;
    pub const BOUNDED_STRING: u8 = 21;
    pub const BOUNDED_WSTRING: u8 = 22;
    /// Added to the element id for `T[N]`.
    pub const ARRAY: u8 = 48;
    /// Added for `T[<=N]`.
    pub const BOUNDED_SEQUENCE: u8 = 96;
    /// Added for `T[]`.
    pub const UNBOUNDED_SEQUENCE: u8 = 144;
}

/// The type of one field, as `type_description_interfaces/msg/FieldType`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldType {
    /// Element type id plus the container offset (48 array, 96 bounded, 144 unbounded).
    pub type_id: u8,
    /// N of `T[N]` or `T[<=N]`, else 0.
    pub capacity: u64,
    /// N of `string<=N` (also as element type), else 0.
    pub string_capacity: u64,
    /// `pkg/msg/Type` of a nested type, else empty.
    pub nested_type_name: String,
}

/// One field of a message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    /// Field name, as in the `.msg`.
    pub name: String,
    /// Type of the field.
    pub field_type: FieldType,
    /// The default value as written in the `.msg` (not part of the hash).
    pub default_value: Option<String>,
}

/// The fields of one message type (`type_description_interfaces/msg/IndividualTypeDescription`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IndividualTypeDescription {
    /// `pkg/msg/Type`.
    pub type_name: String,
    /// The fields, in the order of the `.msg`.
    pub fields: Vec<Field>,
}

/// A type and every type it references (`type_description_interfaces/msg/TypeDescription`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TypeDescription {
    /// The type itself.
    pub type_description: IndividualTypeDescription,
    /// Sorted by `type_name`, each once.
    pub referenced_type_descriptions: Vec<IndividualTypeDescription>,
}

fn package_type_regex() -> &'static Regex {
    static RE: OnceLock<Regex> = OnceLock::new();
    RE.get_or_init(|| {
        Regex::new(r"^([a-zA-Z0-9_]+)/(?:msg/|srv/)?([a-zA-Z0-9_]+)$").expect("valid regex")
    })
}

fn field_type_regex() -> &'static Regex {
    static RE: OnceLock<Regex> = OnceLock::new();
    RE.get_or_init(|| {
        Regex::new(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+").expect("valid regex")
    })
}

/// Splits `pkg/Type`, `pkg/msg/Type` (or `pkg/srv/Type`) into package and type.
pub fn split_type_name(type_name: &str) -> Result<(&str, &str), MsgDefError> {
    let caps = package_type_regex()
        .captures(type_name)
        .ok_or_else(|| MsgDefError::TypeName(type_name.to_owned()))?;
    let package = caps.get(1).map_or("", |m| m.as_str());
    let name = caps.get(2).map_or("", |m| m.as_str());
    Ok((package, name))
}

/// The types a `.msg` text of `package` depends on, as rosbag2 finds them: names as written
/// (`std_msgs/Header`), bare names prefixed with `package/`, sorted, without primitives.
pub fn dependencies(text: &str, package: &str) -> BTreeSet<String> {
    field_type_regex()
        .captures_iter(text)
        .filter_map(|caps| caps.get(1).map(|m| m.as_str()))
        .filter(|t| !PRIMITIVES.contains(t))
        .map(|t| {
            if t.contains('/') {
                t.to_owned()
            } else {
                format!("{package}/{t}")
            }
        })
        .collect()
}

/// The `ros2msg` schema text rosbag2 (Jazzy) writes for `type_name` (`pkg/msg/Type`).
pub fn ros2msg_schema(type_name: &str, lookup: &MsgLookup) -> Result<String, MsgDefError> {
    fn append(
        type_name: &str,
        lookup: &MsgLookup,
        seen: &mut HashSet<String>,
        depth: usize,
    ) -> Result<String, MsgDefError> {
        if depth == 0 {
            return Err(MsgDefError::TooDeep(type_name.to_owned()));
        }
        let (package, name) = split_type_name(type_name)?;
        let text =
            lookup(package, name).ok_or_else(|| MsgDefError::Unknown(type_name.to_owned()))?;
        let mut result = text.clone();
        for dep in dependencies(&text, package) {
            if seen.insert(dep.clone()) {
                result.push('\n');
                result.push_str(&"=".repeat(80));
                result.push_str("\nMSG: ");
                result.push_str(&dep);
                result.push('\n');
                result.push_str(&append(&dep, lookup, seen, depth - 1)?);
            }
        }
        Ok(result)
    }
    append(type_name, lookup, &mut HashSet::new(), MAX_DEPTH)
}

/// Parses the fields of a `.msg` text as `rosidl_adapter` does: tabs are spaces, `#` starts a
/// comment, a line `type name [default]` is a field, a line with `=` a constant (skipped).
/// An empty message gets rosidl's placeholder field `structure_needs_at_least_one_member`.
pub fn parse_msg(type_name: &str, text: &str) -> Result<IndividualTypeDescription, MsgDefError> {
    let (package, name) = split_type_name(type_name)?;
    let full_name = format!("{package}/msg/{name}");
    let syntax = |line: usize, reason: String| MsgDefError::Syntax {
        type_name: full_name.clone(),
        line,
        reason,
    };
    let mut fields = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let raw = raw.replace('\t', " ");
        let line = match raw.find('#') {
            Some(at) => &raw[..at],
            None => &raw[..],
        }
        .trim();
        if line.is_empty() {
            continue;
        }
        let (type_string, rest) = line
            .split_once(' ')
            .ok_or_else(|| syntax(i + 1, format!("`{line}` has a type but no name")))?;
        let rest = rest.trim_start();
        if rest.contains('=') {
            continue; // a constant
        }
        let (field_name, default) = match rest.split_once(' ') {
            Some((n, d)) => (n, Some(d.trim().to_owned()).filter(|d| !d.is_empty())),
            None => (rest, None),
        };
        let field_type =
            parse_field_type(type_string, package).map_err(|reason| syntax(i + 1, reason))?;
        fields.push(Field {
            name: field_name.to_owned(),
            field_type,
            default_value: default,
        });
    }
    if fields.is_empty() {
        fields.push(Field {
            name: "structure_needs_at_least_one_member".to_owned(),
            field_type: FieldType {
                type_id: type_id::UINT8,
                capacity: 0,
                string_capacity: 0,
                nested_type_name: String::new(),
            },
            default_value: None,
        });
    }
    Ok(IndividualTypeDescription {
        type_name: full_name,
        fields,
    })
}

/// The `FieldType` of a `.msg` type string such as `float64[9]`, `string<=5[<=3]`, `Header`.
fn parse_field_type(type_string: &str, package: &str) -> Result<FieldType, String> {
    let bad = || format!("`{type_string}` is not a field type");
    let (base, offset, capacity) = match type_string.find('[') {
        None => (type_string, 0, 0),
        Some(open) => {
            let inner = type_string[open + 1..].strip_suffix(']').ok_or_else(bad)?;
            let base = &type_string[..open];
            if inner.is_empty() {
                (base, type_id::UNBOUNDED_SEQUENCE, 0)
            } else if let Some(n) = inner.strip_prefix("<=") {
                let n = n.parse::<u64>().map_err(|_| bad())?;
                (base, type_id::BOUNDED_SEQUENCE, n)
            } else {
                let n = inner.parse::<u64>().map_err(|_| bad())?;
                (base, type_id::ARRAY, n)
            }
        }
    };
    let primitive = match base {
        "int8" => Some((type_id::INT8, 0)),
        // `.msg` char is an unsigned byte in IDL.
        "uint8" | "char" => Some((type_id::UINT8, 0)),
        "int16" => Some((type_id::INT16, 0)),
        "uint16" => Some((type_id::UINT16, 0)),
        "int32" => Some((type_id::INT32, 0)),
        "uint32" => Some((type_id::UINT32, 0)),
        "int64" => Some((type_id::INT64, 0)),
        "uint64" => Some((type_id::UINT64, 0)),
        "float32" => Some((type_id::FLOAT, 0)),
        "float64" => Some((type_id::DOUBLE, 0)),
        "bool" => Some((type_id::BOOLEAN, 0)),
        "byte" => Some((type_id::BYTE, 0)),
        "string" => Some((type_id::STRING, 0)),
        "wstring" => Some((type_id::WSTRING, 0)),
        _ => {
            if let Some(n) = base.strip_prefix("string<=") {
                Some((type_id::BOUNDED_STRING, n.parse().map_err(|_| bad())?))
            } else if let Some(n) = base.strip_prefix("wstring<=") {
                Some((type_id::BOUNDED_WSTRING, n.parse().map_err(|_| bad())?))
            } else {
                None
            }
        }
    };
    Ok(match primitive {
        Some((id, string_capacity)) => FieldType {
            type_id: id + offset,
            capacity,
            string_capacity,
            nested_type_name: String::new(),
        },
        None => {
            let nested_type_name = match base.split('/').collect::<Vec<_>>()[..] {
                [t] if is_identifier(t) => format!("{package}/msg/{t}"),
                [p, t] if is_identifier(p) && is_identifier(t) => format!("{p}/msg/{t}"),
                [p, "msg", t] if is_identifier(p) && is_identifier(t) => format!("{p}/msg/{t}"),
                _ => return Err(bad()),
            };
            FieldType {
                type_id: type_id::NESTED_TYPE + offset,
                capacity,
                string_capacity: 0,
                nested_type_name,
            }
        }
    })
}

fn is_identifier(s: &str) -> bool {
    !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// The full type description of `type_name`: its fields and those of every type it references.
pub fn type_description(
    type_name: &str,
    lookup: &MsgLookup,
) -> Result<TypeDescription, MsgDefError> {
    let describe = |name: &str| -> Result<IndividualTypeDescription, MsgDefError> {
        let (package, ty) = split_type_name(name)?;
        let text = lookup(package, ty).ok_or_else(|| MsgDefError::Unknown(name.to_owned()))?;
        parse_msg(name, &text)
    };
    let root = describe(type_name)?;
    let mut referenced: BTreeMap<String, IndividualTypeDescription> = BTreeMap::new();
    let mut queue: Vec<String> = nested_names(&root);
    while let Some(name) = queue.pop() {
        if referenced.contains_key(&name) {
            continue;
        }
        if referenced.len() > 10_000 {
            return Err(MsgDefError::TooDeep(type_name.to_owned()));
        }
        let description = describe(&name)?;
        queue.extend(nested_names(&description));
        referenced.insert(name, description);
    }
    // A BTreeMap of ASCII names iterates in Python's sorted() order.
    Ok(TypeDescription {
        type_description: root,
        referenced_type_descriptions: referenced.into_values().collect(),
    })
}

fn nested_names(description: &IndividualTypeDescription) -> Vec<String> {
    description
        .fields
        .iter()
        .filter(|f| !f.field_type.nested_type_name.is_empty())
        .map(|f| f.field_type.nested_type_name.clone())
        .collect()
}

fn json_string(s: &str) -> String {
    serde_json::Value::String(s.to_owned()).to_string()
}

impl IndividualTypeDescription {
    fn hash_json(&self) -> String {
        let fields: Vec<String> = self
            .fields
            .iter()
            .map(|f| {
                let t = &f.field_type;
                format!(
                    "{{\"name\": {}, \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": {}, \"nested_type_name\": {}}}}}",
                    json_string(&f.name),
                    t.type_id,
                    t.capacity,
                    t.string_capacity,
                    json_string(&t.nested_type_name)
                )
            })
            .collect();
        format!(
            "{{\"type_name\": {}, \"fields\": [{}]}}",
            json_string(&self.type_name),
            fields.join(", ")
        )
    }
}

impl TypeDescription {
    /// The exact text that is hashed: Python's `json.dumps` with `', '` and `': '` separators,
    /// keys in declaration order, default values left out.
    pub fn hash_input(&self) -> String {
        let referenced: Vec<String> = self
            .referenced_type_descriptions
            .iter()
            .map(IndividualTypeDescription::hash_json)
            .collect();
        format!(
            "{{\"type_description\": {}, \"referenced_type_descriptions\": [{}]}}",
            self.type_description.hash_json(),
            referenced.join(", ")
        )
    }

    /// The RIHS01 hash: `RIHS01_` and the lowercase hex SHA-256 of [`Self::hash_input`].
    pub fn rihs01(&self) -> String {
        let digest = Sha256::digest(self.hash_input().as_bytes());
        let mut out = String::with_capacity(7 + 64);
        out.push_str("RIHS01_");
        for b in digest {
            out.push_str(&format!("{b:02x}"));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lookup_map(
        files: &'static [(&'static str, &'static str)],
    ) -> impl Fn(&str, &str) -> Option<String> {
        move |pkg, ty| {
            let key = format!("{pkg}/{ty}");
            files
                .iter()
                .find(|(k, _)| *k == key)
                .map(|(_, v)| (*v).to_owned())
        }
    }

    #[test]
    fn header_hash_input_is_the_generators_json() {
        let lookup = lookup_map(&[
            (
                "std_msgs/Header",
                "# c\nbuiltin_interfaces/Time stamp\n\n# x\nstring frame_id\n",
            ),
            ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n"),
        ]);
        let d = type_description("std_msgs/msg/Header", &lookup).unwrap();
        assert_eq!(
            d.hash_input(),
            r#"{"type_description": {"type_name": "std_msgs/msg/Header", "fields": [{"name": "stamp", "type": {"type_id": 1, "capacity": 0, "string_capacity": 0, "nested_type_name": "builtin_interfaces/msg/Time"}}, {"name": "frame_id", "type": {"type_id": 17, "capacity": 0, "string_capacity": 0, "nested_type_name": ""}}]}, "referenced_type_descriptions": [{"type_name": "builtin_interfaces/msg/Time", "fields": [{"name": "sec", "type": {"type_id": 6, "capacity": 0, "string_capacity": 0, "nested_type_name": ""}}, {"name": "nanosec", "type": {"type_id": 7, "capacity": 0, "string_capacity": 0, "nested_type_name": ""}}]}]}"#
        );
        assert_eq!(
            d.rihs01(),
            "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01"
        );
    }

    /// The synthetic message of the notes (every type-id family), checked there against the
    /// real Jazzy generator.
    #[test]
    fn every_type_id_family_matches_the_generator() {
        let lookup = lookup_map(&[
            (
                "edge_test_msgs/Bounded",
                include_str!("../../tests/data/edge_test_msgs/msg/Bounded.msg"),
            ),
            (
                "edge_test_msgs/Empty",
                include_str!("../../tests/data/edge_test_msgs/msg/Empty.msg"),
            ),
            (
                "std_msgs/Header",
                include_str!("msgdefs/std_msgs/msg/Header.msg"),
            ),
            (
                "builtin_interfaces/Time",
                include_str!("msgdefs/builtin_interfaces/msg/Time.msg"),
            ),
        ]);
        let d = type_description("edge_test_msgs/msg/Bounded", &lookup).unwrap();
        let ids: Vec<u8> = d
            .type_description
            .fields
            .iter()
            .map(|f| f.field_type.type_id)
            .collect();
        assert_eq!(
            ids,
            [21, 69, 117, 102, 154, 3, 16, 18, 22, 97, 145, 63, 8],
            "{:?}",
            d.type_description
        );
        assert_eq!(
            d.rihs01(),
            "RIHS01_53e7497673421e15e0ac1ea5571026b8311a68ad72e8ca7c52c97072812fb732"
        );
        let empty = type_description("edge_test_msgs/Empty", &lookup).unwrap();
        assert_eq!(
            empty.rihs01(),
            "RIHS01_f566e9cd15c3a85db8534e2993efbd9ef2a6c02542ad70adea1b6125edc7bd02"
        );
        let f = &d.type_description.fields;
        assert_eq!(
            (f[1].field_type.capacity, f[1].field_type.string_capacity),
            (3, 5)
        );
        assert_eq!(f[12].default_value.as_deref(), Some("42"));
    }

    #[test]
    fn dependencies_are_sorted_as_written_and_skip_primitives() {
        let text = "# Header only in a comment\nstd_msgs/Header header # c\nDiagnosticStatus[] status\n  uint8 OK=0\nfloat64[9]  k\nbuiltin_interfaces/Time[<=3] t\n";
        let deps: Vec<String> = dependencies(text, "diagnostic_msgs").into_iter().collect();
        assert_eq!(
            deps,
            [
                "builtin_interfaces/Time",
                "diagnostic_msgs/DiagnosticStatus",
                "std_msgs/Header"
            ]
        );
    }

    #[test]
    fn schema_lists_each_dependency_once_depth_first() {
        let lookup = lookup_map(&[
            ("a/Root", "b/Mid m\nb/Leaf l\n"),
            ("b/Mid", "Leaf x\n"),
            ("b/Leaf", "int32 v\n"),
        ]);
        let sep = "=".repeat(80);
        assert_eq!(
            ros2msg_schema("a/msg/Root", &lookup).unwrap(),
            format!(
                "b/Mid m\nb/Leaf l\n\n{sep}\nMSG: b/Leaf\nint32 v\n\n{sep}\nMSG: b/Mid\nLeaf x\n"
            )
        );
    }

    #[test]
    fn bad_definitions_are_errors_not_panics() {
        let lookup = lookup_map(&[
            ("p/Loop", "p/Loop next\n"),
            ("p/Bad", "int32\n"),
            ("p/Bad2", "float64[x] a\n"),
            ("p/Bad3", "p/q/r/s a\n"),
        ]);
        // rosbag2 follows a self-reference once.
        let sep = "=".repeat(80);
        assert_eq!(
            ros2msg_schema("p/Loop", &lookup).unwrap(),
            format!("p/Loop next\n\n{sep}\nMSG: p/Loop\np/Loop next\n")
        );
        let chain = |pkg: &str, ty: &str| {
            let n: u32 = ty.strip_prefix('T')?.parse().ok()?;
            Some(format!("{pkg}/T{} next\n", n + 1))
        };
        assert!(matches!(
            ros2msg_schema("p/T0", &chain),
            Err(MsgDefError::TooDeep(_))
        ));
        // A self-reference is one type for the hash.
        assert_eq!(
            type_description("p/Loop", &lookup)
                .unwrap()
                .referenced_type_descriptions
                .len(),
            1
        );
        for t in ["p/Bad", "p/Bad2", "p/Bad3"] {
            let e = type_description(t, &lookup).unwrap_err();
            assert!(matches!(e, MsgDefError::Syntax { line: 1, .. }), "{e}");
        }
        assert_eq!(
            type_description("p/Missing", &lookup).unwrap_err(),
            MsgDefError::Unknown("p/Missing".into())
        );
        assert!(matches!(
            split_type_name("no_slash"),
            Err(MsgDefError::TypeName(_))
        ));
    }
}
