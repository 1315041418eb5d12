//! A node's parameter struct seen as ROS 2 parameters: nested fields become dotted names
//! (`edge.min_contrast`, `gains.joint_a1`), numbers, strings, booleans and their arrays the ROS
//! parameter types. Setting one parameter writes it into the struct's tree, which is then decoded
//! and validated as a whole, so a refused value changes nothing.

use ros2_client::ParameterValue;
use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_yaml_ng::{Mapping, Number, Value};

/// The tree of a parameter struct.
pub fn tree<C: Serialize>(config: &C) -> Result<Value, String> {
    serde_yaml_ng::to_value(config).map_err(|e| e.to_string())
}

/// The struct a tree holds.
pub fn decode<C: DeserializeOwned>(tree: &Value) -> Result<C, String> {
    serde_yaml_ng::from_value(tree.clone()).map_err(|e| e.to_string())
}

fn to_parameter(value: &Value) -> Option<ParameterValue> {
    Some(match value {
        Value::Bool(b) => ParameterValue::Boolean(*b),
        Value::Number(n) if n.is_i64() || n.is_u64() => {
            ParameterValue::Integer(n.as_i64().unwrap_or(i64::MAX))
        }
        Value::Number(n) => ParameterValue::Double(n.as_f64().unwrap_or(f64::NAN)),
        Value::String(s) => ParameterValue::String(s.clone()),
        Value::Sequence(items) => {
            if items.iter().all(|v| v.is_bool()) && !items.is_empty() {
                ParameterValue::BooleanArray(items.iter().filter_map(Value::as_bool).collect())
            } else if items.iter().all(|v| v.is_string()) && !items.is_empty() {
                ParameterValue::StringArray(
                    items
                        .iter()
                        .filter_map(|v| v.as_str().map(String::from))
                        .collect(),
                )
            } else if items.iter().all(|v| v.is_i64() || v.is_u64()) && !items.is_empty() {
                ParameterValue::IntegerArray(items.iter().filter_map(Value::as_i64).collect())
            } else if items.iter().all(Value::is_number) {
                // Numbers with a fraction, or an empty list: doubles, the common case here.
                ParameterValue::DoubleArray(items.iter().filter_map(Value::as_f64).collect())
            } else {
                return None;
            }
        }
        _ => return None,
    })
}

/// The type of a ROS parameter value as `ros2 param describe` names it.
fn type_name(value: &ParameterValue) -> &'static str {
    match value {
        ParameterValue::NotSet => "not set",
        ParameterValue::Boolean(_) => "boolean",
        ParameterValue::Integer(_) => "integer",
        ParameterValue::Double(_) => "double",
        ParameterValue::String(_) => "string",
        ParameterValue::ByteArray(_) => "byte array",
        ParameterValue::BooleanArray(_) => "boolean array",
        ParameterValue::IntegerArray(_) => "integer array",
        ParameterValue::DoubleArray(_) => "double array",
        ParameterValue::StringArray(_) => "string array",
    }
}

fn to_value(value: &ParameterValue) -> Option<Value> {
    Some(match value {
        ParameterValue::Boolean(b) => Value::Bool(*b),
        ParameterValue::Integer(i) => Value::Number(Number::from(*i)),
        ParameterValue::Double(d) => Value::Number(Number::from(*d)),
        ParameterValue::String(s) => Value::String(s.clone()),
        ParameterValue::BooleanArray(v) => {
            Value::Sequence(v.iter().map(|b| Value::Bool(*b)).collect())
        }
        ParameterValue::IntegerArray(v) => {
            Value::Sequence(v.iter().map(|i| Value::Number(Number::from(*i))).collect())
        }
        ParameterValue::DoubleArray(v) => {
            Value::Sequence(v.iter().map(|d| Value::Number(Number::from(*d))).collect())
        }
        ParameterValue::StringArray(v) => {
            Value::Sequence(v.iter().map(|s| Value::String(s.clone())).collect())
        }
        ParameterValue::ByteArray(v) => {
            Value::Sequence(v.iter().map(|b| Value::Number(Number::from(*b))).collect())
        }
        ParameterValue::NotSet => return None,
    })
}

/// Every leaf of `tree` as (dotted name, ROS value), in the struct's order.
pub fn flatten(tree: &Value) -> Vec<(String, ParameterValue)> {
    fn walk(v: &Value, prefix: &str, out: &mut Vec<(String, ParameterValue)>) {
        match v {
            Value::Mapping(m) => {
                for (k, child) in m {
                    let Some(k) = k.as_str() else { continue };
                    let name = if prefix.is_empty() {
                        k.to_string()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    walk(child, &name, out);
                }
            }
            leaf => {
                if let Some(p) = to_parameter(leaf) {
                    out.push((prefix.to_string(), p));
                }
            }
        }
    }
    let mut out = Vec::new();
    walk(tree, "", &mut out);
    out
}

/// The leaf at a dotted name.
pub fn get<'a>(tree: &'a Value, name: &str) -> Option<&'a Value> {
    name.split('.').try_fold(tree, |node, key| {
        node.as_mapping()?.get(Value::String(key.into()))
    })
}

/// Writes `value` at the dotted `name` of `tree`; the name must exist already.
pub fn set(tree: &mut Value, name: &str, value: &ParameterValue) -> Result<(), String> {
    let new = to_value(value).ok_or_else(|| format!("parameter '{name}' cannot be unset"))?;
    let mut node = tree;
    let mut keys = name.split('.').peekable();
    while let Some(key) = keys.next() {
        let map: &mut Mapping = node
            .as_mapping_mut()
            .ok_or_else(|| format!("'{name}' is not a parameter of this node"))?;
        let slot = map
            .get_mut(Value::String(key.into()))
            .ok_or_else(|| format!("'{name}' is not a parameter of this node"))?;
        if keys.peek().is_none() {
            *slot = new;
            return Ok(());
        }
        node = slot;
    }
    Err(format!("'{name}' is not a parameter of this node"))
}

/// What a node does with `ros2 param set name value` (a SetParameters request from anyone on
/// the domain) before it takes it: `Ok(None)` when the parameter has that value already,
/// `Ok(Some((tree, config)))` the node's parameters with it, validated as a whole, and `Err`
/// why it is refused (not a parameter, not of its type, taken only at start-up, out of range).
/// `use_sim_time` is the runtime's own and not handled here.
pub fn try_set<C: crate::config::NodeConfig>(
    tree: &Value,
    name: &str,
    value: &ParameterValue,
    share: &std::path::Path,
) -> Result<Option<(Value, C)>, String> {
    // ROS 2 parameters keep their declared type (rclcpp and rclpy refuse another, and so does
    // ros2-client's store in front of the node's validator): checked here too, so that this is
    // the node's whole decision. Without it an integer array set on a double array decoded
    // (rounded) into the struct, while the stored integers said something else.
    let declared = get(tree, name).and_then(to_parameter);
    if let Some(declared) = declared.filter(|d| {
        !matches!(value, ParameterValue::NotSet)
            && std::mem::discriminant(d) != std::mem::discriminant(value)
    }) {
        return Err(format!(
            "parameter '{name}' is of type {}, not {}: a value of another type is not taken \
             (e.g. write 1.0, not 1, for a double)",
            type_name(&declared),
            type_name(value)
        ));
    }
    let mut new = tree.clone();
    set(&mut new, name, value)?;
    if new == *tree {
        return Ok(None);
    }
    if !C::live(name) {
        return Err(format!(
            "parameter '{name}' takes effect only at start-up; restart the node with -p {name}:=..."
        ));
    }
    let config: C = decode(&new).map_err(|e| format!("{name}: {e}"))?;
    config.validate(share)?;
    Ok(Some((new, config)))
}

/// What the parameters of a node's struct are, for `ros2 param describe`: the doc comments of
/// its fields (through schemars' JSON schema of the struct, so flattened and nested structs and
/// maps are followed as the dotted names go).
pub struct Described {
    root: serde_json::Value,
}

impl Described {
    /// The descriptions of `C`'s fields.
    pub fn of<C: schemars::JsonSchema>() -> Self {
        let schema = schemars::schema_for!(C);
        Described {
            root: schema.as_value().clone(),
        }
    }

    /// The description of the dotted parameter `name` (`edge.min_contrast`,
    /// `gains.joint_a1`), on one line; None for a name the struct does not have or a field
    /// without a doc comment. A map's entries take the map's description unless their own type
    /// has one.
    pub fn description(&self, name: &str) -> Option<String> {
        let mut said = None;
        for (field, of_map) in self.fields(name)? {
            let inherited = if of_map { said.take() } else { None };
            said = self.text(field).or(inherited);
        }
        said
    }

    /// The inclusive range of the dotted parameter `name` (`#[schemars(range(min, max))]` on
    /// its field, both bounds given): what `ros2 param describe` shows as Min and Max value.
    /// The test `ranges_are_those_validate_keeps` holds each to the node's own validation.
    pub fn range(&self, name: &str) -> Option<(f64, f64)> {
        let &(node, _) = self.fields(name)?.last()?;
        let bound = |k: &str| node.get(k).or_else(|| self.resolve(node).get(k))?.as_f64();
        Some((bound("minimum")?, bound("maximum")?))
    }

    /// The schemas of the fields the dotted `name` goes through, outermost first, each with
    /// whether it is a map's entry; None for a name the struct does not have.
    fn fields(&self, name: &str) -> Option<Vec<(&serde_json::Value, bool)>> {
        let mut node = &self.root;
        let mut fields = Vec::new();
        for part in name.split('.') {
            let step = match self.property(node, part) {
                Some(field) => (field, false),
                None => (self.map_entry(node)?, true),
            };
            node = step.0;
            fields.push(step);
        }
        Some(fields)
    }

    /// `node`, or what its `$ref` points to.
    fn resolve<'a>(&'a self, node: &'a serde_json::Value) -> &'a serde_json::Value {
        match node.get("$ref").and_then(|r| r.as_str()) {
            Some(r) => r
                .strip_prefix('#')
                .and_then(|path| self.root.pointer(path))
                .unwrap_or(node),
            None => node,
        }
    }

    /// The schema of the field `name` of the struct `node` (its own properties, then those of
    /// the schemas it combines, as flattened structs and enums appear).
    fn property<'a>(
        &'a self,
        node: &'a serde_json::Value,
        name: &str,
    ) -> Option<&'a serde_json::Value> {
        let node = self.resolve(node);
        if let Some(p) = node.get("properties").and_then(|p| p.get(name)) {
            return Some(p);
        }
        ["allOf", "anyOf", "oneOf"]
            .iter()
            .filter_map(|k| node.get(*k)?.as_array())
            .flatten()
            .find_map(|s| self.property(s, name))
    }

    /// The schema of an entry of the map `node`.
    fn map_entry<'a>(&'a self, node: &'a serde_json::Value) -> Option<&'a serde_json::Value> {
        self.resolve(node)
            .get("additionalProperties")
            .filter(|e| e.is_object())
    }

    /// The title and description of `field`, or of the type it refers to, on one line.
    fn text(&self, field: &serde_json::Value) -> Option<String> {
        let words = |s: &serde_json::Value| {
            let text: Vec<&str> = ["title", "description"]
                .iter()
                .filter_map(|k| s.get(*k)?.as_str())
                .collect();
            (!text.is_empty()).then(|| {
                text.join(" ")
                    .split_whitespace()
                    .collect::<Vec<_>>()
                    .join(" ")
            })
        };
        words(field).or_else(|| words(self.resolve(field)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::NodeConfig;

    /// `$check::<Config>("node", $out)` for each of the five nodes.
    macro_rules! each_node {
        ($check:ident, $out:expr) => {
            $check::<crate::config::SimJointStateConfig>("sim_joint_state", $out);
            $check::<crate::config::SimCameraConfig>("sim_camera", $out);
            $check::<crate::config::EdgeExtractorConfig>("edge_extractor", $out);
            $check::<crate::config::ImpedanceTrajectoryConfig>("impedance_trajectory", $out);
            $check::<crate::config::JointFeedforwardConfig>("joint_feedforward", $out);
        };
    }

    /// The package's share directory: the source tree.
    fn share() -> &'static std::path::Path {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
    }

    /// `node`'s parameters as the package's files give them.
    fn defaults<C: NodeConfig>(node: &str) -> C {
        crate::config::load_with(share(), node, &[], &[]).unwrap()
    }

    /// A value of another ROS type than the parameter's is refused, naming both (found by the
    /// `parameter_services` fuzz target: integers for the double gains were taken, rounded);
    /// one of its type is taken.
    #[test]
    fn a_value_of_another_type_is_refused_naming_both_types() {
        use crate::config::JointFeedforwardConfig;
        let config: JointFeedforwardConfig = defaults("joint_feedforward");
        let t = tree(&config).unwrap();
        let set = |name: &str, value: ParameterValue| {
            try_set::<JointFeedforwardConfig>(&t, name, &value, share()).map(|r| r.is_some())
        };
        let why = set(
            "gains.joint_a1",
            ParameterValue::IntegerArray(vec![4_591_870_180_066_957_722; 15]),
        )
        .unwrap_err();
        assert!(
            why.starts_with(
                "parameter 'gains.joint_a1' is of type double array, not integer array"
            ),
            "{why}"
        );
        let why = set("rejoin_tolerance", ParameterValue::Integer(1)).unwrap_err();
        assert!(why.contains("of type double, not integer"), "{why}");
        let why = set("output", ParameterValue::Double(1.0)).unwrap_err();
        assert!(why.contains("of type string, not double"), "{why}");
        let mut gains = config.gains.gains["joint_a1"].clone();
        gains[0] *= 0.9;
        assert_eq!(
            set("gains.joint_a1", ParameterValue::DoubleArray(gains)),
            Ok(true)
        );
    }

    /// `ros2 param describe` has something to say of every parameter of every node: the doc
    /// comment of its field.
    #[test]
    fn every_parameter_of_every_node_is_described() {
        fn check<C: NodeConfig>(node: &str, missing: &mut Vec<String>) {
            let described = Described::of::<C>();
            for (name, _) in flatten(&tree(&defaults::<C>(node)).unwrap()) {
                match described.description(&name) {
                    Some(d) if d.len() > 10 => {}
                    other => missing.push(format!("{node}: {name}: {other:?}")),
                }
            }
        }
        let mut missing = Vec::new();
        each_node!(check, &mut missing);
        assert!(missing.is_empty(), "not described:\n{}", missing.join("\n"));
    }

    /// Every range `ros2 param describe` shows is the one the node's validation keeps: both
    /// bounds are accepted, a step beyond either is refused.
    #[test]
    fn ranges_are_those_validate_keeps() {
        fn check<C: NodeConfig>(node: &str, ranged: &mut Vec<String>) {
            let share = share();
            let tree = tree(&defaults::<C>(node)).unwrap();
            let described = Described::of::<C>();
            let accepts = |name: &str, value: ParameterValue| {
                let mut t = tree.clone();
                set(&mut t, name, &value)
                    .and_then(|()| decode::<C>(&t))
                    .and_then(|c| c.validate(share))
                    .is_ok()
            };
            for (name, value) in flatten(&tree) {
                let Some((lo, hi)) = described.range(&name) else {
                    continue;
                };
                ranged.push(format!("{node}: {name}"));
                let at = |v: f64| match value {
                    ParameterValue::Integer(_) => ParameterValue::Integer(v as i64),
                    _ => ParameterValue::Double(v),
                };
                let step = match value {
                    ParameterValue::Integer(_) => 1.0,
                    _ => (hi - lo) * 1e-6,
                };
                assert!(accepts(&name, at(lo)), "{node}: {name} = {lo} refused");
                assert!(accepts(&name, at(hi)), "{node}: {name} = {hi} refused");
                assert!(
                    !accepts(&name, at(lo - step)),
                    "{node}: {name} below {lo} taken"
                );
                assert!(
                    !accepts(&name, at(hi + step)),
                    "{node}: {name} above {hi} taken"
                );
            }
        }
        let mut ranged = Vec::new();
        each_node!(check, &mut ranged);
        assert_eq!(
            ranged,
            [
                "sim_camera: period",
                "sim_camera: latency",
                "edge_extractor: joint_history",
                "impedance_trajectory: start_delay",
                "impedance_trajectory: rest_cycles",
            ]
        );
    }

    #[test]
    fn descriptions_follow_flattened_nested_and_map_fields() {
        use crate::config::{ImpedanceTrajectoryConfig, JointFeedforwardConfig};
        let d = Described::of::<ImpedanceTrajectoryConfig>();
        let said = |d: &Described, name: &str| d.description(name).unwrap_or_default();
        // A field of the struct, of a flattened one, of a nested one, of a map's entry.
        assert_eq!(said(&d, "n_i"), "Horizon of the sensed path [cycles].");
        assert_eq!(said(&d, "reference.speed"), "Cruise speed [m/s].");
        assert!(said(&d, "prediction.max_gap").starts_with("Neighbouring points further"));
        assert!(said(&d, "joint_limits.joint_a2.max_acceleration").ends_with("[rad/s^2]."));
        // Doc comments over several lines come as one line.
        assert!(!said(&d, "method").contains('\n'));
        // A map's entries without a type of their own: the map's description.
        let f = Described::of::<JointFeedforwardConfig>();
        assert_eq!(said(&f, "gains.joint_a1"), "K_1..K_{n_d} per joint name.");
        assert_eq!(d.description("no_such"), None);
        assert_eq!(d.description("prediction.no_such"), None);
    }

    use serde::Deserialize;
    use std::collections::BTreeMap;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
    struct Inner {
        min_contrast: f64,
        confirm: u32,
    }
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
    struct Demo {
        method: String,
        #[serde(rename = "D")]
        d: [f64; 3],
        edge: Inner,
        gains: BTreeMap<String, Vec<f64>>,
        enabled: bool,
    }

    #[test]
    fn round_trip_through_ros_parameters() {
        let mut demo = Demo {
            method: "modified".into(),
            d: [0.06, 0.0, 0.0],
            edge: Inner {
                min_contrast: 0.1,
                confirm: 2,
            },
            enabled: true,
            ..Default::default()
        };
        demo.gains.insert("joint_a1".into(), vec![0.5, 1.0]);
        let t = tree(&demo).unwrap();
        let flat = flatten(&t);
        let names: Vec<&str> = flat.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(
            names,
            [
                "method",
                "D",
                "edge.min_contrast",
                "edge.confirm",
                "gains.joint_a1",
                "enabled"
            ]
        );
        assert_eq!(flat[1].1, ParameterValue::DoubleArray(vec![0.06, 0.0, 0.0]));
        assert_eq!(flat[3].1, ParameterValue::Integer(2));
        let mut t2 = t.clone();
        set(
            &mut t2,
            "D",
            &ParameterValue::DoubleArray(vec![0.2, 0.0, 0.0]),
        )
        .unwrap();
        set(&mut t2, "edge.confirm", &ParameterValue::Integer(3)).unwrap();
        let back: Demo = decode(&t2).unwrap();
        assert_eq!(back.d[0], 0.2);
        assert_eq!(back.edge.confirm, 3);
        assert!(set(&mut t2, "edge.nope", &ParameterValue::Integer(3)).is_err());
        // A wrong shape is refused when decoding, before anything changes.
        set(&mut t2, "D", &ParameterValue::DoubleArray(vec![0.2])).unwrap();
        assert!(decode::<Demo>(&t2).is_err());
        assert_eq!(
            get(&t, "edge.min_contrast").and_then(Value::as_f64),
            Some(0.1)
        );
    }
}
