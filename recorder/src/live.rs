//! The live view: the recording's channels served over the Foxglove WebSocket protocol (the
//! `foxglove` crate's server), on 127.0.0.1 by default.
//!
//! The server queues each client's messages and drops the oldest when a client's queue is
//! full (a viewer slower than the data). Those drops are invisible to the sender except for the
//! server's log event; [`ViewerBacklog`] is a `tracing` layer that counts them. On a drop the
//! view halves its data rate ([`Logger::set_decimation`]: every 2nd, 4th, ... state and what
//! answers it), tells the viewer through a status message and its caller through
//! [`RateChange`]; after [`RATE_RECOVERY`] without drops it doubles the rate again, up to the
//! rate it started with. The robot's loop never sees any of this: the view reads from recorder
//! inboxes in its own process.

use std::collections::HashMap;
use std::fmt;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use foxglove::websocket::{Capability, Status};
use foxglove::{Context, RawChannel, Schema, WebSocketServer, WebSocketServerHandle};
use tracing::field::{Field, Visit};
use tracing::{Event, Subscriber};
use tracing_subscriber::layer::Context as LayerContext;
use tracing_subscriber::Layer;

use crate::logger::{Logger, LoggerOptions};
use crate::requests::{request_schema, TaskRequests, TASK_REQUEST_SCHEMA, TASK_REQUEST_TOPIC};
use crate::{RecorderError, Sample};

/// Time without drops after which the view tries twice the rate again.
pub const RATE_RECOVERY: Duration = Duration::from_secs(60);
/// The largest decimation the view drops to: every 256th state.
pub const MAX_DECIMATION: u64 = 256;
/// Id of the viewer status message about the rate.
const RATE_STATUS_ID: &str = "tita.live_rate";

/// Counts the WebSocket server's "client queue full" events (a `tracing` layer; install it with
/// the `foxglove::websocket` target enabled at INFO level).
#[derive(Debug, Clone, Default)]
pub struct ViewerBacklog(Arc<AtomicU64>);

impl ViewerBacklog {
    /// Queue-full events seen so far.
    pub fn events(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

/// Finds the word "full" in an event's message.
struct FullMessage(bool);

impl Visit for FullMessage {
    fn record_str(&mut self, field: &Field, value: &str) {
        if field.name() == "message" && value.contains(" full") {
            self.0 = true;
        }
    }

    fn record_debug(&mut self, field: &Field, value: &dyn fmt::Debug) {
        if field.name() == "message" && format!("{value:?}").contains(" full") {
            self.0 = true;
        }
    }
}

impl<S: Subscriber> Layer<S> for ViewerBacklog {
    fn on_event(&self, event: &Event<'_>, _ctx: LayerContext<'_, S>) {
        if !event.metadata().target().starts_with("foxglove::websocket") {
            return;
        }
        let mut v = FullMessage(false);
        event.record(&mut v);
        if v.0 {
            self.0.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// How to serve.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveOptions {
    /// Channels and derived messages (the description repeats for viewers that connect late).
    pub logger: LoggerOptions,
    /// Address to bind.
    pub host: String,
    /// Port (0: any free port, see [`LiveView::port`]).
    pub port: u16,
    /// Messages queued per client before the server drops the oldest.
    pub backlog_messages: usize,
    /// Take task requests from viewers on the client channel `/task_request` into this (see
    /// [`crate::requests`]); `None`: the view only shows.
    pub task_requests: Option<TaskRequests>,
}

impl LiveOptions {
    /// 127.0.0.1:8765, a 1024-message queue per client, the description every 2 s.
    pub fn new(domain: &str, urdf: &str) -> Self {
        let mut logger = LoggerOptions::new(domain, urdf);
        logger.description_repeat_s = Some(2.0);
        Self {
            logger,
            host: "127.0.0.1".to_owned(),
            port: 8765,
            backlog_messages: 1024,
            task_requests: None,
        }
    }
}

/// A change of the live data rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RateChange {
    /// Decimation before: every n-th state was sent.
    pub from: u64,
    /// Decimation now.
    pub to: u64,
}

impl fmt::Display for RateChange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.to > self.from {
            write!(
                f,
                "the viewer falls behind (its queue overflowed): live data lowered to 1 in {} \
                 states and what answers them (was 1 in {})",
                self.to, self.from
            )
        } else {
            write!(
                f,
                "no drops for {} s: live data raised to 1 in {} states (was 1 in {})",
                RATE_RECOVERY.as_secs(),
                self.to,
                self.from
            )
        }
    }
}

/// A running live view.
pub struct LiveView {
    logger: Logger,
    server: Option<WebSocketServerHandle>,
    _context: Arc<Context>,
    runtime: Option<tokio::runtime::Runtime>,
    backlog: ViewerBacklog,
    seen_backlog_events: u64,
    initial_decimation: u64,
    last_change: Instant,
    /// The advertised `/task_request` channel (its schema for the viewer), kept open.
    _task_request_channel: Option<Arc<RawChannel>>,
}

impl fmt::Debug for LiveView {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LiveView")
            .field("port", &self.port())
            .field("logger", &self.logger)
            .finish_non_exhaustive()
    }
}

impl LiveView {
    /// Starts the server (one runtime worker thread) and creates the channels. `backlog` counts
    /// the server's queue-full events (see [`ViewerBacklog`]).
    pub fn start(opts: &LiveOptions, backlog: ViewerBacklog) -> Result<Self, RecorderError> {
        let context = Context::new();
        let logger = Logger::new(&context, &opts.logger)?;
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("tita-view-ws")
            .enable_all()
            .build()
            .map_err(RecorderError::Runtime)?;
        let info = HashMap::from([
            ("domain".to_owned(), opts.logger.domain.clone()),
            (
                "protocol_version".to_owned(),
                shared_types::PROTOCOL_VERSION.to_string(),
            ),
        ]);
        let mut server = WebSocketServer::new()
            .name("tita view")
            .bind(opts.host.clone(), opts.port)
            .context(&context)
            .message_backlog_size(opts.backlog_messages)
            .server_info(info)
            .tokio_runtime(runtime.handle());
        let mut task_request_channel = None;
        if let Some(requests) = &opts.task_requests {
            server = server
                .capabilities([Capability::ClientPublish])
                .supported_encodings(["json"])
                .listener(Arc::new(requests.clone()));
            let schema = Schema::new(
                TASK_REQUEST_SCHEMA,
                "jsonschema",
                request_schema().into_bytes(),
            );
            task_request_channel = Some(
                context
                    .channel_builder(TASK_REQUEST_TOPIC)
                    .message_encoding("json")
                    .schema(schema)
                    .build_raw()?,
            );
        }
        let server = server.start_blocking()?;
        let seen = backlog.events();
        Ok(Self {
            initial_decimation: logger.decimation(),
            logger,
            server: Some(server),
            _context: context,
            runtime: Some(runtime),
            backlog,
            seen_backlog_events: seen,
            last_change: Instant::now(),
            _task_request_channel: task_request_channel,
        })
    }

    /// The port the server listens on.
    pub fn port(&self) -> u16 {
        self.server.as_ref().map_or(0, WebSocketServerHandle::port)
    }

    /// Connected viewers.
    pub fn clients(&self) -> usize {
        self.server
            .as_ref()
            .map_or(0, WebSocketServerHandle::client_count)
    }

    /// Sends one sample to the subscribed viewers (nothing is encoded for channels nobody
    /// subscribed to).
    pub fn log(&mut self, sample: &Sample) -> Result<(), RecorderError> {
        self.logger.log(sample)
    }

    /// Adapts the data rate to the viewer: returns the change, if any.
    pub fn adapt_rate(&mut self) -> Option<RateChange> {
        let events = self.backlog.events();
        let from = self.logger.decimation();
        let to = if events > self.seen_backlog_events {
            self.seen_backlog_events = events;
            (from * 2).min(MAX_DECIMATION)
        } else if from > self.initial_decimation && self.last_change.elapsed() >= RATE_RECOVERY {
            from / 2
        } else {
            return None;
        };
        self.last_change = Instant::now();
        if to == from {
            return None;
        }
        self.logger.set_decimation(to);
        let change = RateChange { from, to };
        if let Some(s) = &self.server {
            s.publish_status(Status::warning(change.to_string()).with_id(RATE_STATUS_ID));
        }
        Some(change)
    }

    /// The current decimation: every n-th state is sent.
    pub fn decimation(&self) -> u64 {
        self.logger.decimation()
    }

    /// Stops the server and its runtime.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        if let Some(server) = self.server.take() {
            server.stop().wait_blocking();
        }
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_timeout(Duration::from_secs(1));
        }
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        self.shutdown();
    }
}
