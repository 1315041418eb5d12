//! ROS 2 parameter files (`node: ros__parameters: ...`) and `-p name:=value` overrides, turned
//! into each node's typed parameter struct.
//!
//! A file applies to a node through every top-level key that matches the node's fully qualified
//! name: `/**` (every node), `/**/name`, `name`, `/name`, `/ns/name`, `*` for one name segment,
//! and namespaces nested as mappings (`ns: name: ros__parameters:`), as rcl reads them. Sections
//! apply in file order, later ones overriding earlier ones key by key.
//!
//! A parameter the node does not have is an error when the section names the node itself (a typo
//! must not pass silently), and is skipped when it comes from a wildcard section, which is meant
//! for several nodes at once (rclcpp skips undeclared overrides the same way).

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_yaml_ng::{Mapping, Value};

/// Errors from parameter files and overrides.
#[derive(Debug, thiserror::Error)]
pub enum ParamsError {
    /// A parameter file cannot be read.
    #[error("{file}: cannot read: {reason}")]
    Read {
        /// Path of the file.
        file: String,
        /// The I/O error.
        reason: String,
    },
    /// A parameter file is not valid YAML.
    #[error("{file}: not valid YAML: {reason}")]
    Yaml {
        /// Path of the file.
        file: String,
        /// The YAML parser's message.
        reason: String,
    },
    /// A parameter file does not map node names to `ros__parameters` mappings; from
    /// [`to_ros_yaml`], the parameters cannot be written as YAML.
    #[error("{file}: {reason}")]
    Shape {
        /// Path of the file (for [`to_ros_yaml`], the node name).
        file: String,
        /// What is wrong with the structure.
        reason: String,
    },
    /// A section that names the node itself, or a `-p` override, sets a parameter the node
    /// does not have.
    #[error("{source_name}: node '{node}' has no parameter '{name}'{hint}")]
    Unknown {
        /// Where it was set: `file [section pattern]`, or `-p` for an override.
        source_name: String,
        /// Fully qualified name of the node.
        node: String,
        /// Dotted name of the unknown parameter.
        name: String,
        /// Suffix listing the node's top-level parameters, ` (it has: ...)`.
        hint: String,
    },
    /// The merged values do not fit the node's parameter struct (a wrong type, say).
    #[error("{source_name}: parameter of node '{node}': {reason}")]
    Type {
        /// The parameter files read, comma-separated.
        source_name: String,
        /// Fully qualified name of the node.
        node: String,
        /// The deserialiser's message.
        reason: String,
    },
    /// A `-p` override is not `name:=value`, has an empty name segment, or its value is not
    /// valid YAML.
    #[error("bad override '{text}': {reason}")]
    Override {
        /// The override as given.
        text: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A parameter's value failed its node's validation (see [`ParamsError::invalid`]).
    #[error("parameter '{name}' = {value}: {reason}")]
    Invalid {
        /// Name of the parameter.
        name: String,
        /// The rejected value, formatted.
        value: String,
        /// Why it is rejected.
        reason: String,
    },
}

impl ParamsError {
    /// Shorthand for a validation failure of one parameter.
    pub fn invalid(name: &str, value: impl std::fmt::Display, reason: impl Into<String>) -> Self {
        ParamsError::Invalid {
            name: name.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

/// A parsed parameter file.
#[derive(Debug, Clone)]
pub struct ParamFile {
    path: PathBuf,
    root: Mapping,
}

/// Where a set of values came from, and whether unknown keys in it are errors.
#[derive(Debug, Clone)]
struct Section {
    source: String,
    strict: bool,
    values: Mapping,
}

impl ParamFile {
    /// Reads and parses a parameter file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ParamsError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| ParamsError::Read {
            file: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::parse(&text, path)
    }

    /// Parses parameter-file text; `path` names it in errors.
    pub fn parse(text: &str, path: impl AsRef<Path>) -> Result<Self, ParamsError> {
        let path = path.as_ref().to_path_buf();
        let file = path.display().to_string();
        let value: Value = serde_yaml_ng::from_str(text).map_err(|e| ParamsError::Yaml {
            file: file.clone(),
            reason: e.to_string(),
        })?;
        let root = match value {
            Value::Mapping(m) => m,
            Value::Null => Mapping::new(),
            other => {
                return Err(ParamsError::Shape {
                    file,
                    reason: format!(
                        "the top level must map node names to 'ros__parameters', found {}",
                        kind(&other)
                    ),
                })
            }
        };
        let parsed = ParamFile { path, root };
        // Walk once so shape errors surface at load time, not when a node happens to match.
        parsed.sections_for("/__check_only__")?;
        Ok(parsed)
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The sections that apply to the node with fully qualified name `fqn` (e.g. `/sim_camera`
    /// or `/cell1/sim_camera`), in file order.
    fn sections_for(&self, fqn: &str) -> Result<Vec<Section>, ParamsError> {
        let mut out = Vec::new();
        let file = self.path.display().to_string();
        walk(&self.root, "", fqn, &file, &mut out)?;
        Ok(out)
    }
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "nothing",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Sequence(_) => "a list",
        Value::Mapping(_) => "a mapping",
        Value::Tagged(_) => "a tagged value",
    }
}

/// Collects `ros__parameters` sections below `map`, whose keys extend the name `prefix`.
fn walk(
    map: &Mapping,
    prefix: &str,
    fqn: &str,
    file: &str,
    out: &mut Vec<Section>,
) -> Result<(), ParamsError> {
    for (key, value) in map {
        let Some(key) = key.as_str() else {
            return Err(ParamsError::Shape {
                file: file.into(),
                reason: format!("node name keys must be strings, found {key:?}"),
            });
        };
        if key == "ros__parameters" {
            let Value::Mapping(values) = value else {
                return Err(ParamsError::Shape {
                    file: file.into(),
                    reason: format!("'{prefix}: ros__parameters' must be a mapping"),
                });
            };
            let pattern = if prefix.is_empty() { "/" } else { prefix };
            if name_matches(pattern, fqn) {
                out.push(Section {
                    source: format!("{file} [{pattern}]"),
                    strict: !pattern.contains('*'),
                    values: values.clone(),
                });
            }
            continue;
        }
        let Value::Mapping(inner) = value else {
            return Err(ParamsError::Shape {
                file: file.into(),
                reason: format!(
                    "'{key}' holds {} where a node name should hold 'ros__parameters'",
                    kind(value)
                ),
            });
        };
        let name = if key.starts_with('/') || prefix.ends_with('/') {
            format!("{prefix}{key}")
        } else {
            format!("{prefix}/{key}")
        };
        walk(inner, &name, fqn, file, out)?;
    }
    Ok(())
}

/// rcl's node-name patterns: `/**` any number of segments, `*` exactly one.
fn name_matches(pattern: &str, fqn: &str) -> bool {
    let pattern: Vec<&str> = pattern.trim_start_matches('/').split('/').collect();
    let name: Vec<&str> = fqn.trim_start_matches('/').split('/').collect();
    fn rec(p: &[&str], n: &[&str]) -> bool {
        match (p.first(), n.first()) {
            (None, None) => true,
            (Some(&"**"), _) => rec(&p[1..], n) || (!n.is_empty() && rec(p, &n[1..])),
            (Some(&"*"), Some(_)) => rec(&p[1..], &n[1..]),
            (Some(a), Some(b)) if a == b => rec(&p[1..], &n[1..]),
            _ => false,
        }
    }
    // A bare node name ("sim_camera") matches that node in the root namespace only, as in rcl.
    rec(&pattern, &name)
}

/// Parses a `name:=value` override; the value is read as YAML, as `ros2 run ... -p` does.
pub fn parse_override(text: &str) -> Result<(String, Value), ParamsError> {
    let Some((name, value)) = text.split_once(":=") else {
        return Err(ParamsError::Override {
            text: text.into(),
            reason: "expected name:=value".into(),
        });
    };
    if name.is_empty() || name.split('.').any(|s| s.is_empty()) {
        return Err(ParamsError::Override {
            text: text.into(),
            reason: "empty parameter name".into(),
        });
    }
    let value: Value = serde_yaml_ng::from_str(value).map_err(|e| ParamsError::Override {
        text: text.into(),
        reason: e.to_string(),
    })?;
    Ok((name.into(), value))
}

/// Puts `value` at the dotted `name` inside `map`.
fn set_dotted(map: &mut Mapping, name: &str, value: Value) {
    match name.split_once('.') {
        None => {
            map.insert(Value::String(name.into()), value);
        }
        Some((head, rest)) => {
            let entry = map
                .entry(Value::String(head.into()))
                .or_insert_with(|| Value::Mapping(Mapping::new()));
            if !entry.is_mapping() {
                *entry = Value::Mapping(Mapping::new());
            }
            if let Value::Mapping(inner) = entry {
                set_dotted(inner, rest, value);
            }
        }
    }
}

/// Deep merge of `over` into `base`: mappings merge key by key, everything else replaces.
fn merge(base: &mut Mapping, over: &Mapping) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(Value::Mapping(b)), Value::Mapping(o)) => merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

/// Keeps only keys that `known` (the node's defaults) has. A key whose default is an empty
/// mapping (a map keyed by joint name, say) keeps everything below it. Returns dotted names of
/// what was dropped.
fn retain_known(values: &mut Mapping, known: &Mapping, prefix: &str) -> Vec<String> {
    let mut dropped = Vec::new();
    let keys: Vec<Value> = values.keys().cloned().collect();
    for key in keys {
        let name = format!("{prefix}{}", key.as_str().unwrap_or("?"));
        match known.get(&key) {
            None => {
                values.remove(&key);
                dropped.push(name);
            }
            Some(Value::Mapping(k)) if !k.is_empty() => {
                if let Some(Value::Mapping(v)) = values.get_mut(&key) {
                    dropped.extend(retain_known(v, k, &format!("{name}.")));
                }
            }
            Some(_) => {}
        }
    }
    dropped
}

/// The first dotted name in `values` that `known` lacks.
fn first_unknown(values: &Mapping, known: &Mapping, prefix: &str) -> Option<String> {
    for (key, value) in values {
        let name = format!("{prefix}{}", key.as_str().unwrap_or("?"));
        match (known.get(key), value) {
            (None, _) => return Some(name),
            (Some(Value::Mapping(k)), Value::Mapping(v)) if !k.is_empty() => {
                if let Some(n) = first_unknown(v, k, &format!("{name}.")) {
                    return Some(n);
                }
            }
            _ => {}
        }
    }
    None
}

fn known_names(known: &Mapping) -> String {
    known
        .keys()
        .filter_map(|k| k.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Builds a node's parameters: the struct's defaults, then every matching section of `files` in
/// order, then `overrides` (`name:=value`, already parsed) in order.
///
/// `node_fqn` is the fully qualified node name, e.g. `/sim_joint_state`.
pub fn node_params<T>(
    files: &[ParamFile],
    node_fqn: &str,
    overrides: &[(String, Value)],
) -> Result<T, ParamsError>
where
    T: DeserializeOwned + Serialize + Default,
{
    let matched: Vec<(&ParamFile, &str)> = files.iter().map(|f| (f, node_fqn)).collect();
    node_params_matched(&matched, node_fqn, overrides)
}

/// As [`node_params`], each file's sections matched against its own node name: a node renamed
/// with `__node` keeps the package's files as its defaults, matched against the name it was
/// built with, while the user's files match the name it runs under (`node_fqn`, used in errors).
pub fn node_params_matched<T>(
    files: &[(&ParamFile, &str)],
    node_fqn: &str,
    overrides: &[(String, Value)],
) -> Result<T, ParamsError>
where
    T: DeserializeOwned + Serialize + Default,
{
    let node = node_fqn.to_string();
    let known = match serde_yaml_ng::to_value(T::default()) {
        Ok(Value::Mapping(m)) => m,
        _ => Mapping::new(),
    };
    let mut merged = known.clone();
    for (file, match_fqn) in files {
        for mut section in file.sections_for(match_fqn)? {
            if section.strict {
                if let Some(name) = first_unknown(&section.values, &known, "") {
                    return Err(ParamsError::Unknown {
                        source_name: section.source,
                        node,
                        name,
                        hint: format!(" (it has: {})", known_names(&known)),
                    });
                }
            } else {
                retain_known(&mut section.values, &known, "");
            }
            merge(&mut merged, &section.values);
        }
    }
    for (name, value) in overrides {
        let mut single = Mapping::new();
        set_dotted(&mut single, name, value.clone());
        if first_unknown(&single, &known, "").is_some() {
            return Err(ParamsError::Unknown {
                source_name: "-p".into(),
                node,
                name: name.clone(),
                hint: format!(" (it has: {})", known_names(&known)),
            });
        }
        merge(&mut merged, &single);
    }
    serde_yaml_ng::from_value(Value::Mapping(merged)).map_err(|e| ParamsError::Type {
        source_name: files
            .iter()
            .map(|(f, _)| f.path.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        node,
        reason: e.to_string(),
    })
}

/// Loads several files and builds a node's parameters from them (see [`node_params`]).
pub fn load_node_params<T>(
    paths: &[PathBuf],
    node_fqn: &str,
    overrides: &[(String, Value)],
) -> Result<T, ParamsError>
where
    T: DeserializeOwned + Serialize + Default,
{
    let files = paths
        .iter()
        .map(ParamFile::load)
        .collect::<Result<Vec<_>, _>>()?;
    node_params(&files, node_fqn, overrides)
}

/// Writes parameters as a ROS parameter file for one node.
pub fn to_ros_yaml<T: Serialize>(node_name: &str, params: &T) -> Result<String, ParamsError> {
    let mut section = Mapping::new();
    let values = serde_yaml_ng::to_value(params).map_err(|e| ParamsError::Shape {
        file: node_name.into(),
        reason: e.to_string(),
    })?;
    section.insert(Value::String("ros__parameters".into()), values);
    let mut root = Mapping::new();
    root.insert(Value::String(node_name.into()), Value::Mapping(section));
    serde_yaml_ng::to_string(&root).map_err(|e| ParamsError::Shape {
        file: node_name.into(),
        reason: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;
    use std::collections::BTreeMap;

    #[derive(Debug, Serialize, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields, default)]
    struct Demo {
        rate: f64,
        name: String,
        gains: BTreeMap<String, Vec<f64>>,
        inner: Inner,
    }
    #[derive(Debug, Serialize, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields, default)]
    struct Inner {
        depth: i64,
    }
    impl Default for Demo {
        fn default() -> Self {
            Demo {
                rate: 1.0,
                name: "x".into(),
                gains: BTreeMap::new(),
                inner: Inner::default(),
            }
        }
    }
    impl Default for Inner {
        fn default() -> Self {
            Inner { depth: 3 }
        }
    }

    fn file(text: &str) -> ParamFile {
        ParamFile::parse(text, "test.yaml").unwrap()
    }

    #[test]
    fn sections_match_like_rcl() {
        for (pattern, fqn, want) in [
            ("/**", "/a", true),
            ("/**", "/ns/a", true),
            ("/a", "/a", true),
            ("/a", "/ns/a", false),
            ("/ns/a", "/ns/a", true),
            ("/*/a", "/ns/a", true),
            ("/*/a", "/a", false),
            ("/**/a", "/x/y/a", true),
            ("/**/a", "/a", true),
            ("/**/a", "/b", false),
        ] {
            assert_eq!(name_matches(pattern, fqn), want, "{pattern} vs {fqn}");
        }
    }

    #[test]
    fn wildcard_then_node_then_override() {
        let f = file(
            "/**:\n  ros__parameters:\n    rate: 2.0\n    other_nodes_param: 1\n\
             demo:\n  ros__parameters:\n    name: y\n    inner:\n      depth: 5\n    gains:\n      j1: [1.0, 2.0]\n",
        );
        let over = vec![parse_override("inner.depth:=7").unwrap()];
        let d: Demo = node_params(&[f], "/demo", &over).unwrap();
        assert_eq!(d.rate, 2.0);
        assert_eq!(d.name, "y");
        assert_eq!(d.inner.depth, 7);
        assert_eq!(d.gains["j1"], vec![1.0, 2.0]);
    }

    #[test]
    fn nested_namespace_form() {
        let f = file("cell:\n  demo:\n    ros__parameters:\n      rate: 4.0\n");
        let d: Demo = node_params(std::slice::from_ref(&f), "/cell/demo", &[]).unwrap();
        assert_eq!(d.rate, 4.0);
        let d: Demo = node_params(&[f], "/demo", &[]).unwrap();
        assert_eq!(d.rate, 1.0);
    }

    #[test]
    fn unknown_names_in_the_node_section_are_errors() {
        let f = file("demo:\n  ros__parameters:\n    rtae: 2.0\n");
        let e = node_params::<Demo>(&[f], "/demo", &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("rtae") && e.contains("test.yaml") && e.contains("rate"),
            "{e}"
        );
        let f = file("demo:\n  ros__parameters:\n    inner:\n      deep: 1\n");
        let e = node_params::<Demo>(&[f], "/demo", &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("inner.deep"), "{e}");
        let e = node_params::<Demo>(&[], "/demo", &[parse_override("nope:=1").unwrap()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("nope"), "{e}");
    }

    #[test]
    fn type_errors_and_bad_files_name_the_problem() {
        let f = file("demo:\n  ros__parameters:\n    rate: fast\n");
        let e = node_params::<Demo>(&[f], "/demo", &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("rate") || e.contains("f64"), "{e}");
        let e = ParamFile::parse("demo: [1, 2]", "bad.yaml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.yaml") && e.contains("demo"), "{e}");
        let e = ParamFile::parse("demo: {ros__parameters: 3}", "bad.yaml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("ros__parameters"), "{e}");
        let e = ParamFile::parse("a: [", "bad.yaml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("not valid YAML"), "{e}");
        let e = ParamFile::load("/no/such.yaml").unwrap_err().to_string();
        assert!(e.contains("/no/such.yaml"), "{e}");
        assert!(parse_override("rate=1").is_err());
        assert!(parse_override(":=1").is_err());
    }

    #[test]
    fn written_files_read_back() {
        let mut d = Demo::default();
        d.gains.insert("joint_a1".into(), vec![0.5, 0.25]);
        let text = to_ros_yaml("demo", &d).unwrap();
        let back: Demo = node_params(&[file(&text)], "/demo", &[]).unwrap();
        assert_eq!(back, d);
    }
}
