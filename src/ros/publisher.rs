//! A node's publisher that does not lose a message silently: a sample DDS refuses (the
//! reliable send window full past its blocking time, a serialisation error) is counted per
//! topic, and [`crate::ros::node::RosNode`] says so in its next `/diagnostics` report (WARN
//! at least, the topic, how many and the last error) and on stderr and `/rosout`. A command
//! that never left the process is a fault a cell integrator must see, not a `let _ =`.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use ros2_client::dds::Publisher as DdsPublisher;
use serde::Serialize;

/// What one publisher could not publish, shared with the node that reports it.
#[derive(Debug)]
pub(crate) struct Unpublished {
    /// The topic as the user gave it (before remapping).
    pub topic: String,
    /// Messages refused since the start.
    pub count: AtomicU64,
    /// The last refusal, as DDS said it.
    pub last_error: Mutex<String>,
}

/// A publisher created by [`crate::ros::node::RosNode::publisher`].
pub struct Publisher<M: Serialize> {
    inner: DdsPublisher<M>,
    unpublished: Arc<Unpublished>,
}

impl<M: Serialize> std::fmt::Debug for Publisher<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Publisher")
            .field("topic", &self.unpublished.topic)
            .finish_non_exhaustive()
    }
}

impl<M: Serialize> Publisher<M> {
    pub(crate) fn new(inner: DdsPublisher<M>, topic: &str) -> (Self, Arc<Unpublished>) {
        let unpublished = Arc::new(Unpublished {
            topic: topic.to_string(),
            count: AtomicU64::new(0),
            last_error: Mutex::new(String::new()),
        });
        (
            Publisher {
                inner,
                unpublished: unpublished.clone(),
            },
            unpublished,
        )
    }

    /// Publishes `message`; false when DDS refused it (counted, reported by the node).
    pub fn publish(&self, message: M) -> bool {
        match self.inner.publish(message) {
            Ok(()) => true,
            Err(e) => {
                self.unpublished.count.fetch_add(1, Ordering::Relaxed);
                // Without the data: an image's Debug would be megabytes.
                let e = e.forget_data();
                *self
                    .unpublished
                    .last_error
                    .lock()
                    .unwrap_or_else(|p| p.into_inner()) = format!("{e}");
                false
            }
        }
    }
}

/// The refusals of a node's publishers since the last report: (topic, new refusals, last
/// error) for each topic that had any, and the total since the start.
#[derive(Debug, Default)]
pub(crate) struct Refusals {
    publishers: Vec<Arc<Unpublished>>,
    reported: Vec<u64>,
}

impl Refusals {
    pub fn watch(&mut self, unpublished: Arc<Unpublished>) {
        self.publishers.push(unpublished);
        self.reported.push(0);
    }

    /// The topics with refusals since the last call, and the total since the start.
    pub fn since_last(&mut self) -> (Vec<(String, u64, String)>, u64) {
        let mut new = Vec::new();
        let mut total = 0;
        for (p, reported) in self.publishers.iter().zip(self.reported.iter_mut()) {
            let count = p.count.load(Ordering::Relaxed);
            total += count;
            if count > *reported {
                let last = p
                    .last_error
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .clone();
                new.push((p.topic.clone(), count - *reported, last));
                *reported = count;
            }
        }
        (new, total)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn refused(topic: &str, n: u64, why: &str) -> Arc<Unpublished> {
        Arc::new(Unpublished {
            topic: topic.into(),
            count: AtomicU64::new(n),
            last_error: Mutex::new(why.into()),
        })
    }

    #[test]
    fn refusals_are_reported_once_each_with_the_topic_and_the_last_error() {
        let commands = refused("/commands", 0, "");
        let images = refused("/image", 2, "Write operation timed out while blocking");
        let mut refusals = Refusals::default();
        refusals.watch(commands.clone());
        refusals.watch(images.clone());
        assert_eq!(
            refusals.since_last(),
            (
                vec![(
                    "/image".to_string(),
                    2,
                    "Write operation timed out while blocking".to_string()
                )],
                2
            )
        );
        // Nothing new: nothing to say, the total stays.
        assert_eq!(refusals.since_last(), (vec![], 2));
        commands.count.fetch_add(3, Ordering::Relaxed);
        *commands.last_error.lock().unwrap() = "Serialization error: x".into();
        assert_eq!(
            refusals.since_last(),
            (
                vec![(
                    "/commands".to_string(),
                    3,
                    "Serialization error: x".to_string()
                )],
                5
            )
        );
    }
}
