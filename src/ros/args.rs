//! The standard ROS 2 command-line arguments of a node, as rcl reads them:
//! `--ros-args` followed by `-r from:=to` (`--remap`, also `node:from:=to`), `-r __node:=name`,
//! `-r __ns:=/ns`, `-p name:=value` (`--param`, also `node:name:=value`), `--params-file FILE`,
//! `--log-level LEVEL` (or `logger:=LEVEL`), `--enable-rosout-logs`, `--disable-rosout-logs`,
//! `--enable-stdout-logs`, `--disable-stdout-logs`, up to `--` or the end. ros2-client does not
//! read any of these, so this module does. Unknown arguments are errors that name them.

use std::path::PathBuf;

use serde_yaml_ng::Value;

/// A bad command line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArgsError {
    /// An argument outside `--ros-args`, or an unknown flag; holds the argument.
    #[error("unknown argument '{0}' (this node takes only ROS arguments: --ros-args -r from:=to -p name:=value --params-file FILE --log-level LEVEL)")]
    Unknown(String),
    /// A flag came last, without the value it takes.
    #[error("{flag} needs a value")]
    MissingValue {
        /// The flag, as given (e.g. `-r`).
        flag: String,
    },
    /// A value that does not parse or is not a valid name.
    #[error("bad {what} '{text}': {reason}")]
    Bad {
        /// What the value is: remap, node name, namespace, parameter or log level.
        what: &'static str,
        /// The value as given.
        text: String,
        /// Why it is refused.
        reason: String,
    },
}

/// One `-r` rule.
#[derive(Debug, Clone, PartialEq)]
pub struct Remap {
    /// Only for this node name, when given as `node:from:=to`.
    pub node: Option<String>,
    /// Topic name to replace, as the node would use it.
    pub from: String,
    /// Topic name to use instead.
    pub to: String,
}

/// Log levels of `--log-level`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum LogLevel {
    /// Detail for debugging.
    Debug,
    /// Normal operation (the default).
    Info,
    /// Something unexpected that the node handles (`warn` or `warning`).
    Warn,
    /// A failure the node reports and may recover from.
    Error,
    /// A failure the node does not survive.
    Fatal,
}

impl std::str::FromStr for LogLevel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "debug" => Ok(LogLevel::Debug),
            "info" => Ok(LogLevel::Info),
            "warn" | "warning" => Ok(LogLevel::Warn),
            "error" => Ok(LogLevel::Error),
            "fatal" => Ok(LogLevel::Fatal),
            other => Err(format!(
                "'{other}' is not one of debug, info, warn, error, fatal"
            )),
        }
    }
}

/// Everything the command line said.
#[derive(Debug, Clone, PartialEq)]
pub struct RosArgs {
    /// Topic remap rules `-r from:=to`, in command-line order.
    pub remaps: Vec<Remap>,
    /// Node name from `-r __node:=name` (also `__name:=`).
    pub node_name: Option<String>,
    /// Namespace from `-r __ns:=/ns`.
    pub namespace: Option<String>,
    /// `-p` overrides: (node it is for, if given; dotted name; value parsed as YAML).
    pub params: Vec<(Option<String>, String, Value)>,
    /// `--params-file` YAML files, in order, loaded after the package's own.
    pub params_files: Vec<PathBuf>,
    /// `--log-level`: lowest level logged (default info).
    pub log_level: LogLevel,
    /// Log to `/rosout` (`--enable-rosout-logs`/`--disable-rosout-logs`; default on).
    pub rosout_logs: bool,
    /// Log to stderr (`--enable-stdout-logs`/`--disable-stdout-logs`; default on).
    pub stdout_logs: bool,
}

impl Default for RosArgs {
    fn default() -> Self {
        RosArgs {
            remaps: Vec::new(),
            node_name: None,
            namespace: None,
            params: Vec::new(),
            params_files: Vec::new(),
            log_level: LogLevel::Info,
            rosout_logs: true,
            stdout_logs: true,
        }
    }
}

fn is_name(s: &str) -> bool {
    !s.is_empty()
        && !s.starts_with(|c: char| c.is_ascii_digit())
        && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// Splits `[node:]left:=right`.
fn split_rule<'a>(
    text: &'a str,
    what: &'static str,
) -> Result<(Option<&'a str>, &'a str, &'a str), ArgsError> {
    let Some((left, right)) = text.split_once(":=") else {
        return Err(ArgsError::Bad {
            what,
            text: text.into(),
            reason: "expected from:=to".into(),
        });
    };
    // A node prefix is `name:` before the rule, with no `/` in it (topic names use `/`).
    match left.split_once(':') {
        Some((node, rest)) if is_name(node) => Ok((Some(node), rest, right)),
        Some(_) => Err(ArgsError::Bad {
            what,
            text: text.into(),
            reason: "a node prefix must be a plain node name".into(),
        }),
        None => Ok((None, left, right)),
    }
}

/// Parses the arguments after the program name. Arguments outside `--ros-args` are errors.
pub fn parse(args: &[String]) -> Result<RosArgs, ArgsError> {
    let mut out = RosArgs::default();
    let mut in_ros = false;
    let mut it = args.iter();
    while let Some(arg) = it.next() {
        if arg == "--ros-args" {
            in_ros = true;
            continue;
        }
        if !in_ros {
            return Err(ArgsError::Unknown(arg.clone()));
        }
        let mut value = |flag: &str| {
            it.next()
                .cloned()
                .ok_or_else(|| ArgsError::MissingValue { flag: flag.into() })
        };
        match arg.as_str() {
            "--" => in_ros = false,
            "-r" | "--remap" => {
                let text = value(arg)?;
                let (node, from, to) = split_rule(&text, "remap")?;
                match from {
                    "__node" | "__name" => {
                        if !is_name(to) {
                            return Err(ArgsError::Bad {
                                what: "node name",
                                text: to.into(),
                                reason: "letters, digits and _ only, not starting with a digit"
                                    .into(),
                            });
                        }
                        out.node_name = Some(to.into());
                    }
                    "__ns" => {
                        let ok = to.starts_with('/')
                            && (to == "/"
                                || (!to.ends_with('/') && to[1..].split('/').all(is_name)));
                        if !ok {
                            return Err(ArgsError::Bad {
                                what: "namespace",
                                text: to.into(),
                                reason: "must be absolute, like /cell1".into(),
                            });
                        }
                        out.namespace = Some(to.into());
                    }
                    _ => {
                        for name in [from, to] {
                            let valid = !name.is_empty()
                                && !name.contains("//")
                                && !name.ends_with('/')
                                && name
                                    .trim_start_matches('/')
                                    .trim_start_matches("~/")
                                    .split('/')
                                    .all(is_name);
                            if !valid {
                                return Err(ArgsError::Bad {
                                    what: "remap",
                                    text: text.clone(),
                                    reason: format!("'{name}' is not a valid topic name"),
                                });
                            }
                        }
                        out.remaps.push(Remap {
                            node: node.map(String::from),
                            from: from.into(),
                            to: to.into(),
                        });
                    }
                }
            }
            "-p" | "--param" => {
                let text = value(arg)?;
                let (node, name, raw) = split_rule(&text, "parameter")?;
                if name.is_empty() || !name.split('.').all(is_name) {
                    return Err(ArgsError::Bad {
                        what: "parameter",
                        text: text.clone(),
                        reason: format!("'{name}' is not a parameter name"),
                    });
                }
                let parsed: Value = serde_yaml_ng::from_str(raw).map_err(|e| ArgsError::Bad {
                    what: "parameter",
                    text: text.clone(),
                    reason: e.to_string(),
                })?;
                out.params
                    .push((node.map(String::from), name.into(), parsed));
            }
            "--params-file" => out.params_files.push(PathBuf::from(value(arg)?)),
            "--log-level" => {
                let text = value(arg)?;
                // `logger:=level` sets one logger; this node has one, so take the level.
                let level = text.rsplit_once(":=").map_or(text.as_str(), |(_, l)| l);
                out.log_level = level.parse().map_err(|reason| ArgsError::Bad {
                    what: "log level",
                    text: text.clone(),
                    reason,
                })?;
            }
            "--enable-rosout-logs" => out.rosout_logs = true,
            "--disable-rosout-logs" => out.rosout_logs = false,
            "--enable-stdout-logs" => out.stdout_logs = true,
            "--disable-stdout-logs" => out.stdout_logs = false,
            // Accepted for compatibility with launch files; nothing to do here.
            "--disable-external-lib-logs" | "--enable-external-lib-logs" => {}
            other => return Err(ArgsError::Unknown(other.into())),
        }
    }
    Ok(out)
}

impl RosArgs {
    /// The node's name: `__node` or the default.
    pub fn node_name<'a>(&'a self, default: &'a str) -> &'a str {
        self.node_name.as_deref().unwrap_or(default)
    }

    /// The node's namespace: `__ns` or `/`.
    pub fn namespace(&self) -> &str {
        self.namespace.as_deref().unwrap_or("/")
    }

    /// Fully qualified node name.
    pub fn node_fqn(&self, default: &str) -> String {
        let ns = self.namespace();
        if ns == "/" {
            format!("/{}", self.node_name(default))
        } else {
            format!("{ns}/{}", self.node_name(default))
        }
    }

    /// A topic name as the node uses it: expanded against the namespace and the node name
    /// (`~`), then remapped by the first rule for this node whose `from` expands to the same.
    pub fn resolve_topic(&self, default_node: &str, name: &str) -> String {
        let node = self.node_name(default_node);
        let expand = |n: &str| -> String {
            if n.starts_with('/') {
                n.to_string()
            } else if let Some(rest) = n.strip_prefix("~/") {
                format!("{}/{rest}", self.node_fqn(default_node))
            } else if self.namespace() == "/" {
                format!("/{n}")
            } else {
                format!("{}/{n}", self.namespace())
            }
        };
        let full = expand(name);
        self.remaps
            .iter()
            .filter(|r| r.node.as_deref().is_none_or(|n| n == node))
            .find(|r| expand(&r.from) == full)
            .map_or(full, |r| expand(&r.to))
    }

    /// The `-p` overrides that apply to this node, in order.
    pub fn param_overrides(&self, default_node: &str) -> Vec<(String, Value)> {
        let node = self.node_name(default_node);
        self.params
            .iter()
            .filter(|(n, _, _)| n.as_deref().is_none_or(|n| n == node))
            .map(|(_, name, value)| (name.clone(), value.clone()))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(args: &[&str]) -> Result<RosArgs, ArgsError> {
        parse(&args.iter().map(|s| s.to_string()).collect::<Vec<_>>())
    }

    #[test]
    fn remaps_names_namespaces_and_params() {
        let a = p(&[
            "--ros-args",
            "-r",
            "__node:=extractor2",
            "-r",
            "__ns:=/cell1",
            "-r",
            "/camera/image_raw:=/cam_left/image",
            "-r",
            "other_node:edge:=nope",
            "-p",
            "D:=[0.1, 0.0, 0.0]",
            "-p",
            "extractor2:edge.min_contrast:=0.2",
            "-p",
            "someone_else:x:=1",
            "--params-file",
            "/tmp/a.yaml",
            "--log-level",
            "edge_extractor:=debug",
        ])
        .unwrap();
        assert_eq!(a.node_fqn("edge_extractor"), "/cell1/extractor2");
        assert_eq!(
            a.resolve_topic("edge_extractor", "/camera/image_raw"),
            "/cam_left/image"
        );
        // Relative names expand against the namespace; rules for other nodes do not apply.
        assert_eq!(a.resolve_topic("edge_extractor", "edge"), "/cell1/edge");
        assert_eq!(
            a.resolve_topic("edge_extractor", "~/status"),
            "/cell1/extractor2/status"
        );
        let overrides = a.param_overrides("edge_extractor");
        assert_eq!(overrides.len(), 2);
        assert_eq!(overrides[1].0, "edge.min_contrast");
        assert_eq!(a.params_files, [PathBuf::from("/tmp/a.yaml")]);
        assert_eq!(a.log_level, LogLevel::Debug);
    }

    #[test]
    fn relative_rules_match_relative_and_absolute_uses() {
        let a = p(&["--ros-args", "-r", "joint_states:=/robot1/joint_states"]).unwrap();
        assert_eq!(
            a.resolve_topic("n", "/joint_states"),
            "/robot1/joint_states"
        );
        assert_eq!(a.resolve_topic("n", "joint_states"), "/robot1/joint_states");
    }

    #[test]
    fn bad_arguments_are_named() {
        for (args, want) in [
            (vec!["--frobnicate"], "--frobnicate"),
            (vec!["--ros-args", "--frobnicate"], "--frobnicate"),
            (vec!["--ros-args", "-r"], "needs a value"),
            (vec!["--ros-args", "-r", "a=b"], "from:=to"),
            (vec!["--ros-args", "-r", "__ns:=cell"], "absolute"),
            (vec!["--ros-args", "-r", "__node:=9x"], "node name"),
            (
                vec!["--ros-args", "-r", "a//b:=c"],
                "not a valid topic name",
            ),
            (vec!["--ros-args", "-p", "x:=[1, 2"], "parameter"),
            (vec!["--ros-args", "-p", "a..b:=1"], "not a parameter name"),
            (vec!["--ros-args", "--log-level", "loud"], "loud"),
            (vec!["--ros-args", "--", "extra"], "extra"),
        ] {
            let e = p(&args).unwrap_err().to_string();
            assert!(e.contains(want), "{args:?}: {e}");
        }
        assert_eq!(p(&[]).unwrap(), RosArgs::default());
    }
}
