//! What a node reports on `/diagnostics`, typed: a [`Health`] (level and message, chosen by
//! [`Health::cascade`]: the first problem that applies, else OK) and one serde struct of values
//! per node (`SimJointStateDiagnostics`, ..., in each node's module). The node runtime turns the
//! struct into the status's key/value pairs (numbers and booleans as their text, strings as they
//! are, anything else as JSON) once a second and at once when the health changes; `launch`, the
//! tests and any reader decode the same struct back from a status. [`Percentiles`] is a latency
//! as the statuses carry it: `p50 / p99 / max` in microseconds.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// The level of a status (`diagnostic_msgs/DiagnosticStatus`'s OK, WARN, ERROR, STALE).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    /// The node works as it should.
    Ok = 0,
    /// The node works, degraded or with a problem worth attention.
    Warn = 1,
    /// The node cannot do its job (e.g. an input stopped).
    Error = 2,
    /// No recent information.
    Stale = 3,
}

impl Level {
    /// The `level` byte of the message.
    pub fn byte(self) -> u8 {
        self as u8
    }
}

/// A node's state in one level and a sentence.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Health {
    /// How well the node works.
    pub level: Level,
    /// The state in one sentence, e.g. `images stopped`.
    pub message: String,
}

impl Health {
    /// OK, with `message`.
    pub fn ok(message: impl Into<String>) -> Self {
        Health {
            level: Level::Ok,
            message: message.into(),
        }
    }

    /// A warning, with `message`.
    pub fn warn(message: impl Into<String>) -> Self {
        Health {
            level: Level::Warn,
            message: message.into(),
        }
    }

    /// An error, with `message`.
    pub fn error(message: impl Into<String>) -> Self {
        Health {
            level: Level::Error,
            message: message.into(),
        }
    }

    /// The first of `problems` that applies (they come in the node's order of importance:
    /// an input that stopped before a degraded mode before a passing warning), else
    /// `otherwise`.
    ///
    /// ```
    /// use edge_servo::nodes::diagnostics::{Health, Level};
    /// let stale = true;
    /// let h = Health::cascade(
    ///     [
    ///         stale.then(|| Health::error("images stopped")),
    ///         Some(Health::warn("waiting for camera_info")),
    ///     ],
    ///     Health::ok("extracting"),
    /// );
    /// assert_eq!((h.level, h.message.as_str()), (Level::Error, "images stopped"));
    /// ```
    pub fn cascade(
        problems: impl IntoIterator<Item = Option<Health>>,
        otherwise: Health,
    ) -> Health {
        problems.into_iter().flatten().next().unwrap_or(otherwise)
    }

    /// The state, and an event since the last report that must not go unsaid behind it (a
    /// report shows one state; a hold that ended before the report is not one): the event is
    /// appended to the message, at the worse of the two levels.
    ///
    /// ```
    /// use edge_servo::nodes::diagnostics::{Health, Level};
    /// let h = Health::warn("bridging").with_event(Some(Health::error("held the last command")));
    /// assert_eq!(h.level, Level::Error);
    /// assert_eq!(h.message, "bridging; since the last report: held the last command");
    /// assert_eq!(Health::ok("commanding").with_event(None), Health::ok("commanding"));
    /// ```
    pub fn with_event(self, event: Option<Health>) -> Health {
        match event {
            None => self,
            Some(e) => Health {
                level: self.level.max(e.level),
                message: format!("{}; since the last report: {}", self.message, e.message),
            },
        }
    }
}

/// p50, p99 and the maximum of a latency or deviation [s], `None` without samples. On the wire
/// (a status value) `"p50 / p99 / max"` in whole microseconds, or `-`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Percentiles(pub Option<[f64; 3]>);

impl Percentiles {
    /// The 99th percentile [s], `None` without samples.
    pub fn p99(&self) -> Option<f64> {
        self.0.map(|p| p[1])
    }

    /// The maximum [s], `None` without samples.
    pub fn max(&self) -> Option<f64> {
        self.0.map(|p| p[2])
    }

    /// The wire text.
    pub fn text(&self) -> String {
        match self.0 {
            Some([a, b, c]) => format!("{:.0} / {:.0} / {:.0}", a * 1e6, b * 1e6, c * 1e6),
            None => "-".into(),
        }
    }

    /// From the wire text; None if it is neither `-` nor three numbers.
    pub fn parse(text: &str) -> Option<Self> {
        if text.trim() == "-" {
            return Some(Percentiles(None));
        }
        let us: Vec<f64> = text
            .split('/')
            .map(|v| v.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .ok()?;
        let [p50, p99, max] = us[..] else {
            return None;
        };
        Some(Percentiles(Some([p50 * 1e-6, p99 * 1e-6, max * 1e-6])))
    }
}

impl Serialize for Percentiles {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.text())
    }
}

impl<'de> Deserialize<'de> for Percentiles {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        Percentiles::parse(&text).ok_or_else(|| {
            serde::de::Error::custom(format!(
                "'{text}' is not 'p50 / p99 / max' in microseconds, nor '-'"
            ))
        })
    }
}

/// A time in seconds that may be missing, as a status value: the number (to the millisecond),
/// or `-`.
pub mod seconds_or_dash {
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes the seconds rounded to the millisecond, or `-` for `None`.
    pub fn serialize<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(v) => s.serialize_f64((v * 1e3).round() / 1e3),
            None => s.serialize_str("-"),
        }
    }

    /// Reads a number of seconds, or `-` as `None`; fails on any other text.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Wire {
            Seconds(f64),
            Text(String),
        }
        match Wire::deserialize(d)? {
            Wire::Seconds(v) => Ok(Some(v)),
            Wire::Text(t) if t == "-" => Ok(None),
            Wire::Text(t) => Err(serde::de::Error::custom(format!(
                "'{t}' is neither seconds nor '-'"
            ))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_round_trip_through_their_text() {
        let p = Percentiles(Some([25e-6, 26_005e-6, 59_025e-6]));
        assert_eq!(p.text(), "25 / 26005 / 59025");
        let back = Percentiles::parse(&p.text()).unwrap();
        assert!((back.max().unwrap() - 0.059025).abs() < 1e-12);
        assert_eq!(Percentiles::parse("-"), Some(Percentiles(None)));
        assert_eq!(Percentiles::parse("1 / 2"), None);
        assert_eq!(Percentiles::parse("a / b / c"), None);
        let json = serde_json::to_value(p).unwrap();
        assert_eq!(json, "25 / 26005 / 59025");
        assert!(serde_json::from_value::<Percentiles>("soon".into()).is_err());
    }

    #[test]
    fn the_cascade_takes_the_first_problem_that_applies() {
        let h = Health::cascade([None, Some(Health::warn("b")), Some(Health::error("c"))], {
            Health::ok("fine")
        });
        assert_eq!(h, Health::warn("b"));
        assert_eq!(
            Health::cascade([None], Health::ok("fine")),
            Health::ok("fine")
        );
        assert!(Level::Error > Level::Warn && Level::Warn > Level::Ok);
        assert_eq!(Level::Stale.byte(), 3);
    }

    /// The tests read reports through `DiagnosticStatus::decode` into the node's struct: a
    /// value that is missing, renamed or no longer a number must fail the decode, not read as 0.
    #[cfg(feature = "ros")]
    #[test]
    fn a_missing_or_renamed_value_fails_the_decode() {
        use crate::nodes::edge_extractor::EdgeExtractorDiagnostics;
        use crate::ros::msg::DiagnosticStatus;
        let mut report = EdgeExtractorDiagnostics::default();
        report.counters.observations_valid = 7;
        let status = |values| DiagnosticStatus {
            values,
            ..Default::default()
        };
        let values = DiagnosticStatus::key_values(&report);
        assert!(values.iter().any(|kv| kv.key == "observations_valid"));
        let back: EdgeExtractorDiagnostics = status(values.clone()).decode().unwrap();
        assert_eq!(back, report);

        let missing = values
            .iter()
            .filter(|kv| kv.key != "observations_valid")
            .cloned()
            .collect();
        assert_eq!(status(missing).decode::<EdgeExtractorDiagnostics>(), None);
        let mut renamed = values.clone();
        for kv in &mut renamed {
            if kv.key == "observations_valid" {
                kv.key = "valid_observations".into();
            }
        }
        assert_eq!(status(renamed).decode::<EdgeExtractorDiagnostics>(), None);
        let mut text = values;
        for kv in &mut text {
            if kv.key == "observations_valid" {
                kv.value = "many".into();
            }
        }
        assert_eq!(status(text).decode::<EdgeExtractorDiagnostics>(), None);
    }
}
