//! The ROS 2 node `e2e_steer` on `ros2-client` (DDS backend, RustDDS).
//!
//! [`RosNode`] owns the DDS participant (built from [`RosEnv`], so
//! `ROS_DOMAIN_ID` and the discovery range are honoured), the ros2-client
//! context and node, the spinner thread (discovery, graph, parameters) and one
//! thread per subscription. Subscriptions deliver each message to a callback
//! on their own thread ([`RosNode::subscribe`]); the live node's camera
//! callback only overwrites its single frame slot there, so inference never
//! queues behind the camera. Publishers ([`RosPublisher`]) are plain handles
//! that can be moved to the thread that publishes.
//!
//! Shutdown is orderly (it avoids RustDDS's "Cannot remove Reader GUID" log
//! burst): drop every [`RosPublisher`] first, then [`RosNode::shutdown`] (or
//! drop) stops the subscription threads (which drop their subscriptions),
//! drops the node (which stops the spinner), joins the spinner thread, waits
//! briefly, then drops the context. A test checks that no ERROR is logged.

use super::env::RosEnv;
use crate::msgs::RosType;
use futures::{future, StreamExt};
use ros2_client::{Context, MessageTypeName, Name, Node, NodeName, NodeOptions, QosProfile};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// The node's name on the ROS 2 graph.
pub const NODE_NAME: &str = "e2e_steer";

/// How long shutdown waits for each thread to stop before leaving it behind.
const THREAD_STOP_TIMEOUT: Duration = Duration::from_secs(2);
/// The pause between the spinner's end and dropping the context.
const SPINNER_SETTLE: Duration = Duration::from_millis(100);

/// Why a ROS 2 entity could not be created or used.
#[derive(Debug, thiserror::Error)]
pub enum RosError {
    #[error("ROS 2 environment: {0}")]
    Env(#[from] super::env::RosEnvError),
    #[error("cannot create the DDS participant on domain {domain_id} (discovery range {range}): {reason}")]
    Participant {
        domain_id: u16,
        range: &'static str,
        reason: String,
    },
    #[error("cannot create the ROS 2 context: {0}")]
    Context(String),
    #[error("cannot create node '{name}' in namespace '{namespace}': {reason}")]
    Node {
        name: String,
        namespace: String,
        reason: String,
    },
    #[error("cannot start thread '{name}': {source}")]
    Thread {
        name: String,
        source: std::io::Error,
    },
    #[error("bad topic name '{topic}': {reason}")]
    TopicName { topic: String, reason: String },
    #[error("cannot create {kind} on '{topic}' ({type_name}): {reason}")]
    Endpoint {
        kind: &'static str,
        topic: String,
        type_name: String,
        reason: String,
    },
    #[error("publish on '{topic}' failed: {reason}")]
    Publish { topic: String, reason: String },
}

/// Metadata of one received message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RxInfo {
    /// When RustDDS received the sample, ns since the Unix epoch (the clock
    /// the image header stamps use). Falls back to the wall clock when the
    /// middleware gave none.
    pub recv_unix_ns: u64,
    /// The publisher's DDS source timestamp, ns since the Unix epoch.
    pub source_unix_ns: Option<u64>,
    /// The publisher's sequence number.
    pub sequence: i64,
    /// The publisher's GID (the DDS writer GUID, zero-padded to 24 bytes):
    /// who sent it, for the log (random per process, not a credential).
    pub publisher: [u8; 24],
}

impl RxInfo {
    /// The publisher GID in hex, as `ros2 topic info -v` prints it.
    pub fn publisher_hex(&self) -> String {
        let n = self
            .publisher
            .iter()
            .rposition(|&b| b != 0)
            .map_or(0, |i| i + 1)
            .max(16);
        self.publisher[..n]
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }
}

impl RxInfo {
    fn from_message_info(mi: &ros2_client::MessageInfo) -> Self {
        let to_ns = |t: ros2_client::ROSTime| u64::try_from(t.to_nanos()).ok();
        Self {
            recv_unix_ns: mi
                .received_timestamp()
                .and_then(to_ns)
                .unwrap_or_else(wall_clock_ns),
            source_unix_ns: mi.source_timestamp().and_then(to_ns),
            sequence: mi.sequence_number(),
            publisher: {
                let mut p = [0u8; 24];
                let g = mi.publisher_gid();
                let b = g.as_bytes();
                let n = b.len().min(24);
                p[..n].copy_from_slice(&b[..n]);
                p
            },
        }
    }
}

/// Wall-clock time, ns since the Unix epoch (0 if the clock is before 1970).
pub fn wall_clock_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// Counters of one subscription, shared with its thread.
#[derive(Debug, Default)]
pub struct SubscriptionStats {
    received: AtomicU64,
    errors: AtomicU64,
}

impl SubscriptionStats {
    /// Messages delivered to the callback.
    pub fn received(&self) -> u64 {
        self.received.load(Ordering::Relaxed)
    }
    /// Samples that could not be read or decoded (logged, then dropped).
    pub fn errors(&self) -> u64 {
        self.errors.load(Ordering::Relaxed)
    }
}

/// A message struct of the core (`crate::msgs`) as ros2-client carries it.
/// ros2-client wants its `Message` marker on the type it (de)serialises,
/// and the core crate does not depend on ros2-client, so this transparent
/// wrapper (the same CDR bytes as the struct) carries the marker.
#[derive(Debug, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Wire<M>(pub M);

impl<M: WireMessage> ros2_client::Message for Wire<M> {}

/// What a message struct needs to go on the wire.
pub trait WireMessage: Serialize + DeserializeOwned {}
impl<M: Serialize + DeserializeOwned> WireMessage for M {}

/// A typed publisher on one topic. Never blocks the caller: reliable
/// profiles in [`super::qos`] use `WhenFull::Fail`.
pub struct RosPublisher<M: WireMessage> {
    inner: ros2_client::Publisher<Wire<M>>,
    topic: String,
    published: AtomicU64,
    failed: AtomicU64,
}

impl<M: WireMessage> RosPublisher<M> {
    /// Publishes one message.
    pub fn publish(&self, msg: M) -> Result<(), RosError> {
        match self.inner.publish(Wire(msg)) {
            Ok(()) => {
                self.published.fetch_add(1, Ordering::Relaxed);
                Ok(())
            }
            Err(e) => {
                self.failed.fetch_add(1, Ordering::Relaxed);
                Err(RosError::Publish {
                    topic: self.topic.clone(),
                    reason: e.to_string(),
                })
            }
        }
    }
    /// The ROS 2 topic name.
    pub fn topic(&self) -> &str {
        &self.topic
    }
    /// Messages accepted by the middleware.
    pub fn published(&self) -> u64 {
        self.published.load(Ordering::Relaxed)
    }
    /// Publish calls that failed.
    pub fn failed(&self) -> u64 {
        self.failed.load(Ordering::Relaxed)
    }
}

struct Worker {
    name: String,
    stop: Option<futures::channel::oneshot::Sender<()>>,
    handle: JoinHandle<()>,
}

/// The ROS 2 node `e2e_steer` (see the module documentation).
pub struct RosNode {
    workers: Vec<Worker>,
    spinner: Option<JoinHandle<()>>,
    node: Option<Node>,
    context: Option<Context>,
    env: RosEnv,
    fqn: String,
    stopped: Arc<AtomicBool>,
}

impl RosNode {
    /// Creates the participant, context and node `namespace`/`e2e_steer`, and
    /// starts the spinner thread. `namespace` is `/` normally.
    pub fn new(env: &RosEnv, namespace: &str) -> Result<Self, RosError> {
        Self::with_name(env, namespace, NODE_NAME)
    }

    /// As [`RosNode::new`] with another node name (test peers, tools).
    pub fn with_name(env: &RosEnv, namespace: &str, name: &str) -> Result<Self, RosError> {
        for w in &env.warnings {
            tracing::warn!("{w}");
        }
        let participant = env
            .participant_builder()
            .build()
            .map_err(|e| RosError::Participant {
                domain_id: env.domain_id,
                range: env.range.as_str(),
                reason: e.to_string(),
            })?;
        let context = Context::from_domain_participant(participant)
            .map_err(|e| RosError::Context(e.to_string()))?;
        let node_err = |reason: String| RosError::Node {
            name: name.to_string(),
            namespace: namespace.to_string(),
            reason,
        };
        let node_name = NodeName::new(namespace, name).map_err(|e| node_err(format!("{e:?}")))?;
        let mut node = context
            .new_node(node_name, NodeOptions::new().enable_rosout(true))
            .map_err(|e| node_err(format!("{e:?}")))?;
        let fqn = node.fully_qualified_name();
        let spinner = node
            .spinner()
            .map_err(|e| node_err(format!("spinner: {e}")))?;
        let thread_name = "ros2-spinner".to_string();
        let handle = std::thread::Builder::new()
            .name(thread_name.clone())
            .spawn(move || {
                if let Err(e) = futures::executor::block_on(spinner.spin()) {
                    tracing::error!("ROS 2 spinner stopped with an error: {e}");
                }
            })
            .map_err(|source| RosError::Thread {
                name: thread_name,
                source,
            })?;
        tracing::info!(
            node = %fqn,
            domain_id = env.domain_id,
            discovery_range = env.range.as_str(),
            "ROS 2 node started"
        );
        Ok(Self {
            workers: Vec::new(),
            spinner: Some(handle),
            node: Some(node),
            context: Some(context),
            env: env.clone(),
            fqn,
            stopped: Arc::new(AtomicBool::new(false)),
        })
    }

    /// The settings the participant was built with.
    pub fn env(&self) -> &RosEnv {
        &self.env
    }

    /// `/namespace/e2e_steer`.
    pub fn fully_qualified_name(&self) -> &str {
        &self.fqn
    }

    fn node_mut(&mut self) -> &mut Node {
        // `node` is only None after shutdown, which consumes self.
        match self.node.as_mut() {
            Some(n) => n,
            None => unreachable!("RosNode used after shutdown"),
        }
    }

    fn topic<M: RosType>(
        &mut self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<rustdds::Topic, RosError> {
        let name = Name::parse(topic).map_err(|e| RosError::TopicName {
            topic: topic.to_string(),
            reason: format!("{e:?}"),
        })?;
        self.node_mut()
            .create_topic(&name, MessageTypeName::new(M::PACKAGE, M::NAME), qos)
            .map_err(|e| RosError::Endpoint {
                kind: "topic",
                topic: topic.to_string(),
                type_name: M::dds_type_name(),
                reason: e.to_string(),
            })
    }

    /// A typed publisher on `topic` (absolute, e.g. `/e2e_steer/steering_cmd`,
    /// or relative to the node's namespace).
    pub fn publisher<M>(
        &mut self,
        topic: &str,
        qos: QosProfile,
    ) -> Result<RosPublisher<M>, RosError>
    where
        M: WireMessage + RosType,
    {
        let t = self.topic::<M>(topic, &qos)?;
        let inner = self
            .node_mut()
            .create_publisher::<Wire<M>>(&t, Some(qos))
            .map_err(|e| RosError::Endpoint {
                kind: "publisher",
                topic: topic.to_string(),
                type_name: M::dds_type_name(),
                reason: e.to_string(),
            })?;
        Ok(RosPublisher {
            inner,
            topic: topic.to_string(),
            published: AtomicU64::new(0),
            failed: AtomicU64::new(0),
        })
    }

    /// Subscribes to `topic`; `on_msg` runs on a dedicated thread for every
    /// message, in arrival order. Keep it short (e.g. write a slot). Read or
    /// decode errors are counted in the returned stats and logged (the first
    /// and then every 100th), never passed on.
    pub fn subscribe<M, F>(
        &mut self,
        topic: &str,
        qos: QosProfile,
        mut on_msg: F,
    ) -> Result<Arc<SubscriptionStats>, RosError>
    where
        M: WireMessage + RosType + Send + 'static,
        F: FnMut(M, RxInfo) + Send + 'static,
    {
        let t = self.topic::<M>(topic, &qos)?;
        let sub = self
            .node_mut()
            .create_subscription::<Wire<M>>(&t, Some(qos))
            .map_err(|e| RosError::Endpoint {
                kind: "subscription",
                topic: topic.to_string(),
                type_name: M::dds_type_name(),
                reason: e.to_string(),
            })?;
        let stats = Arc::new(SubscriptionStats::default());
        let (stop_tx, stop_rx) = futures::channel::oneshot::channel::<()>();
        let thread_name = format!("ros2-sub{}", topic.replace('/', "-"));
        let topic_owned = topic.to_string();
        let st = Arc::clone(&stats);
        let handle = std::thread::Builder::new()
            .name(thread_name.chars().take(15).collect())
            .spawn(move || {
                let receive = async {
                    let stream = sub.async_stream();
                    futures::pin_mut!(stream);
                    while let Some(item) = stream.next().await {
                        match item {
                            Ok((msg, info)) => {
                                st.received.fetch_add(1, Ordering::Relaxed);
                                on_msg(msg.0, RxInfo::from_message_info(&info));
                            }
                            Err(e) => {
                                let n = st.errors.fetch_add(1, Ordering::Relaxed);
                                if n % 100 == 0 {
                                    tracing::warn!(topic = %topic_owned, errors = n + 1, "dropped a sample: {e:?}");
                                }
                            }
                        }
                    }
                };
                {
                    futures::pin_mut!(receive);
                    futures::executor::block_on(future::select(receive, stop_rx));
                }
                drop(sub);
            })
            .map_err(|source| RosError::Thread { name: thread_name.clone(), source })?;
        self.workers.push(Worker {
            name: thread_name,
            stop: Some(stop_tx),
            handle,
        });
        Ok(stats)
    }

    /// Remote subscriptions discovered on `topic` (absolute name).
    pub fn subscription_count(&self, topic: &str) -> usize {
        self.node
            .as_ref()
            .map_or(0, |n| n.subscription_count(topic))
    }

    /// Remote publishers discovered on `topic` (absolute name).
    pub fn publisher_count(&self, topic: &str) -> usize {
        self.node.as_ref().map_or(0, |n| n.publisher_count(topic))
    }

    /// Orderly shutdown (see the module documentation). Drop every
    /// [`RosPublisher`] before calling it.
    pub fn shutdown(mut self) {
        self.shutdown_inner();
    }

    fn shutdown_inner(&mut self) {
        if self.stopped.swap(true, Ordering::SeqCst) {
            return;
        }
        for w in &mut self.workers {
            if let Some(stop) = w.stop.take() {
                let _ = stop.send(());
            }
        }
        for w in self.workers.drain(..) {
            join_with_timeout(&w.name, w.handle);
        }
        // Dropping the node signals the spinner to stop. (Calling
        // `stop_spinner()` first makes the node's Drop log "Cannot notify
        // spin task to stop: Closed" once the spinner has exited.)
        drop(self.node.take());
        if let Some(h) = self.spinner.take() {
            join_with_timeout("ros2-spinner", h);
        }
        std::thread::sleep(SPINNER_SETTLE);
        drop(self.context.take());
        tracing::info!(node = %self.fqn, "ROS 2 node stopped");
    }
}

impl Drop for RosNode {
    fn drop(&mut self) {
        self.shutdown_inner();
    }
}

fn join_with_timeout(name: &str, handle: JoinHandle<()>) {
    let deadline = Instant::now() + THREAD_STOP_TIMEOUT;
    while !handle.is_finished() {
        if Instant::now() >= deadline {
            tracing::warn!(
                thread = name,
                "thread did not stop in time; leaving it behind"
            );
            return;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    if handle.join().is_err() {
        tracing::error!(thread = name, "thread panicked");
    }
}
