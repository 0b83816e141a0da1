//! One edge between processes: an iceoryx2 publish-subscribe service of byte
//! slices with a [`ShmHeader`], plus an event service to wake readers.
//!
//! The runtime (producer and consumer children) and the transport benchmark
//! both go through these types, so the bench measures the runtime's path.

use crate::error::{TransportError, TransportOp};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use radarflow_core::message::{FRAME_ID_CAPACITY, MessageHeader, MessageLayout};
use std::ops::ControlFlow;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// The iceoryx2 service flavour: inter-process, ports usable from any thread
/// (samples travel from a receiving thread to the node's thread).
pub type Svc = ipc_threadsafe::Service;

/// Most tensors a message crossing processes may have.
pub const MAX_TENSORS: usize = 8;
/// Highest rank of a tensor crossing processes.
pub const MAX_RANK: usize = 8;

/// `flags` bit: end of stream (no payload).
pub const FLAG_EOS: u32 = 1;

/// The user header of every sample: what a [`MessageHeader`] carries, the
/// message's end-to-end origin time, the tensor shapes (so open-shaped ports
/// need no side channel), the schema fingerprint and the per-publisher
/// sequence that reveals overflow drops.
///
/// `repr(C)` with an explicit, versioned type name, so separately built
/// binaries agree: iceoryx2 refuses to connect ports whose header type names
/// (or sizes) differ, so a binary with another layout fails at connection
/// instead of misreading samples. Bump the version on any layout change
/// (v2: `origin_ns`).
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("radarflow::ShmHeader.v2")]
#[repr(C)]
pub struct ShmHeader {
    /// FNV-1a of the producing port's resolved schema text.
    pub schema_hash: u64,
    /// Position among this publisher's samples, from 0 (gaps are drops).
    pub edge_seq: u64,
    /// [`MessageHeader::sequence`].
    pub sequence: u64,
    /// [`MessageHeader::stamp_ns`].
    pub stamp_ns: u64,
    /// The message's origin ([`Message::origin_ns`]): `CLOCK_MONOTONIC`
    /// nanoseconds, one clock for every process of the machine; 0 for none.
    ///
    /// [`Message::origin_ns`]: radarflow_core::message::Message::origin_ns
    pub origin_ns: u64,
    /// [`MessageHeader::frame_id`], NUL padded.
    pub frame_id: [u8; FRAME_ID_CAPACITY],
    /// [`FLAG_EOS`].
    pub flags: u32,
    /// Tensors in the message.
    pub tensors: u32,
    /// Rank of each tensor.
    pub ranks: [u32; MAX_TENSORS],
    /// Shape of each tensor (first `ranks[i]` entries).
    pub shapes: [[u64; MAX_RANK]; MAX_TENSORS],
}

impl ShmHeader {
    /// A header with nothing set.
    pub fn empty(schema_hash: u64) -> ShmHeader {
        ShmHeader {
            schema_hash,
            edge_seq: 0,
            sequence: 0,
            stamp_ns: 0,
            origin_ns: 0,
            frame_id: [0; FRAME_ID_CAPACITY],
            flags: 0,
            tensors: 0,
            ranks: [0; MAX_TENSORS],
            shapes: [[0; MAX_RANK]; MAX_TENSORS],
        }
    }

    /// Fills in the message header, the origin and the layout's shapes.
    pub fn describe(
        &mut self,
        header: &MessageHeader,
        origin_ns: Option<u64>,
        layout: &MessageLayout,
    ) -> Result<(), TransportError> {
        self.sequence = header.sequence;
        self.stamp_ns = header.stamp_ns;
        self.origin_ns = origin_ns.unwrap_or(0);
        let name = header.frame_id.as_str().as_bytes();
        self.frame_id = [0; FRAME_ID_CAPACITY];
        self.frame_id[..name.len()].copy_from_slice(name);
        let tensors = layout.tensors();
        if tensors.len() > MAX_TENSORS {
            return Err(TransportError::new(
                TransportOp::Describe,
                format!(
                    "a message crossing processes has at most {MAX_TENSORS} tensors, this one {}",
                    tensors.len()
                ),
            ));
        }
        self.tensors = tensors.len() as u32;
        for (i, t) in tensors.iter().enumerate() {
            if t.shape.len() > MAX_RANK {
                return Err(TransportError::new(
                    TransportOp::Describe,
                    format!(
                        "tensor `{}` has rank {}; across processes the most is {MAX_RANK}",
                        t.name,
                        t.shape.len()
                    ),
                ));
            }
            self.ranks[i] = t.shape.len() as u32;
            for (d, n) in t.shape.iter().enumerate() {
                self.shapes[i][d] = *n as u64;
            }
        }
        Ok(())
    }

    /// The message header it carries.
    pub fn message_header(&self) -> MessageHeader {
        let end = self
            .frame_id
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(FRAME_ID_CAPACITY);
        let frame = std::str::from_utf8(&self.frame_id[..end]).unwrap_or("");
        MessageHeader {
            sequence: self.sequence,
            stamp_ns: self.stamp_ns,
            frame_id: radarflow_core::message::FrameId::new(frame).unwrap_or_default(),
        }
    }

    /// The origin it carries, if any (see [`ShmHeader::origin_ns`]).
    pub fn origin(&self) -> Option<u64> {
        (self.origin_ns != 0).then_some(self.origin_ns)
    }

    /// The shapes it carries, one per tensor.
    pub fn shapes(&self) -> Vec<Vec<usize>> {
        (0..(self.tensors as usize).min(MAX_TENSORS))
            .map(|i| {
                self.shapes[i][..(self.ranks[i] as usize).min(MAX_RANK)]
                    .iter()
                    .map(|&n| n as usize)
                    .collect()
            })
            .collect()
    }

    /// Whether this is the end-of-stream marker.
    pub fn is_eos(&self) -> bool {
        self.flags & FLAG_EOS != 0
    }
}

impl Default for ShmHeader {
    fn default() -> Self {
        ShmHeader::empty(0)
    }
}

/// FNV-1a, 64 bits: the schema fingerprint in [`ShmHeader::schema_hash`].
pub fn fnv1a(text: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// How one service is laid out; producers, consumers and the supervisor
/// open it with the same spec.
#[derive(Clone, Debug, PartialEq)]
pub struct ServiceSpec {
    /// Service name, unique per run: `radarflow/<run>/<node>/<port>`.
    pub name: String,
    /// Largest payload of one sample.
    pub slot_bytes: usize,
    /// Subscribers.
    pub readers: usize,
    /// Buffer of each subscriber.
    pub depth: usize,
    /// Samples a subscriber may hold outside its buffer.
    pub in_flight: usize,
    /// Samples a publisher may have lent at once.
    pub loans: usize,
    /// Full buffer: overwrite the oldest sample (`drop_oldest`) instead of
    /// making the publisher wait (`block`).
    pub safe_overflow: bool,
}

/// A node (an iceoryx2 participant) that leaves signals to radarflow.
pub fn open_node(name: &str) -> Result<Node<Svc>, TransportError> {
    // iceoryx2 warns that it runs on its default config: not news here.
    set_log_level_from_env_or(LogLevel::Error);
    let name = NodeName::new(name).map_err(|e| {
        TransportError::iox(TransportOp::OpenNode, format!("node name {name:?}"), e)
    })?;
    let node = NodeBuilder::new()
        .name(&name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(|e| {
            TransportError::iox(TransportOp::OpenNode, "cannot create an iceoryx2 node", e)
        })?;
    restrict_global_segment(Path::new(SHM_DIR));
    Ok(node)
}

/// Where POSIX shared memory lives (Linux).
pub const SHM_DIR: &str = "/dev/shm";

/// Makes iceoryx2's global management segments of this user owner-only.
///
/// iceoryx2 creates every segment of a service (its data, its ports, its
/// connections) readable and writable by the owner alone, but the global
/// management segment (`iox2_*.global_mgmt`, a counter of nodes) with read
/// and write for everyone, and offers no setting for it (it is created with
/// global access unless its `dev_permissions` feature is on, which widens
/// everything instead). So each radarflow process takes the group and other
/// bits off the ones this user owns: another user cannot then touch the
/// counter that names this user's nodes. (A segment another user owns is
/// theirs; it is left alone.)
pub fn restrict_global_segment(shm_dir: &Path) {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let Ok(entries) = std::fs::read_dir(shm_dir) else {
        return;
    };
    // SAFETY: geteuid has no preconditions and cannot fail.
    let me = unsafe { libc::geteuid() };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(name) = name.to_str() else { continue };
        if !(name.starts_with("iox2_") && name.ends_with(".global_mgmt")) {
            continue;
        }
        let Ok(meta) = e.metadata() else { continue };
        if meta.uid() != me || meta.permissions().mode() & 0o077 == 0 {
            continue;
        }
        let mode = meta.permissions().mode() & 0o700;
        if let Err(err) = std::fs::set_permissions(e.path(), std::fs::Permissions::from_mode(mode))
        {
            tracing::warn!(file = %e.path().display(), "cannot make it owner-only: {err}");
        }
    }
}

/// Removes what dead iceoryx2 nodes left behind (a crashed child, an earlier
/// run killed hard): their ports, and their shared memory and files.
pub fn cleanup_dead_nodes(node: &Node<Svc>) {
    remove_half_created_nodes(
        Path::new(&Config::global_config().global.node_dir().to_string()),
        HALF_CREATED_AGE,
    );
    let mut state = node.try_cleanup_dead_nodes();
    if state.failed_cleanups > 0 && remove_stray_tags() {
        let again = node.try_cleanup_dead_nodes();
        state.cleanups += again.cleanups;
        state.failed_cleanups = again.failed_cleanups;
    }
    if state.cleanups > 0 || state.failed_cleanups > 0 {
        tracing::debug!(
            cleaned = state.cleanups,
            failed = state.failed_cleanups,
            "removed resources of dead iceoryx2 nodes"
        );
    }
}

/// Removes the port and service tags left in the folder of a dead node that
/// iceoryx2 could not finish cleaning up; whether any was removed.
///
/// A process killed while it creates a port or opens a service leaves a tag
/// (`<node>/iox2_<id>.port_tag`, `.service_tag`) that the service never got
/// to know. iceoryx2's
/// cleanup of the dead node then removes the node's details but stops at
/// the folder, which is not empty, and fails the same way on every later
/// try. A dead node (iceoryx2's own verdict) whose details are gone has been
/// cleaned up but for such tags: they are removed, so the cleanup can end.
fn remove_stray_tags() -> bool {
    let node_dir = Config::global_config().global.node_dir().to_string();
    let mut dead = Vec::new();
    let _ = Node::<Svc>::list(Config::global_config(), |n| {
        if let NodeState::Dead(v) = n {
            dead.push(iceoryx2::node::NodeView::id(&v).value().to_string());
        }
        CallbackProgression::Continue
    });
    let mut removed = false;
    for id in dead {
        let dir = Path::new(&node_dir).join(id);
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        let files: Vec<_> = entries.flatten().map(|e| e.path()).collect();
        let only_tags = files.iter().all(|f| {
            f.extension()
                .and_then(|x| x.to_str())
                .is_some_and(|x| x == "port_tag" || x == "service_tag")
        });
        if files.is_empty() || !only_tags {
            continue;
        }
        for f in files {
            removed |= std::fs::remove_file(&f).is_ok();
        }
    }
    removed
}

/// How old the remains of a node's creation must be to be taken for those of
/// a process that died while creating it (creation takes milliseconds).
const HALF_CREATED_AGE: Duration = Duration::from_secs(10);

/// Removes the remains of iceoryx2 nodes whose process died while creating
/// them (a child killed in its first milliseconds).
///
/// iceoryx2 creates a node's details (`<id>/iox2_node.details`), then its
/// monitor: a context file created write-only (mode 0200) while the node is
/// "starting", then the state file, then the context's final mode. A
/// process that dies before the end leaves a node that is neither alive nor
/// dead to iceoryx2 (no state file, or a context still 0200), which nothing
/// ever cleans up. Such remains older than `min_age` are removed here; a node
/// with a state file is iceoryx2's to judge.
pub fn remove_half_created_nodes(node_dir: &Path, min_age: Duration) {
    use std::os::unix::fs::PermissionsExt;
    let Ok(entries) = std::fs::read_dir(node_dir) else {
        return;
    };
    let mut ids = std::collections::BTreeSet::new();
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(name) = name.to_str() else { continue };
        if let Some(id) = name
            .strip_prefix("iox2_")
            .and_then(|n| n.strip_suffix(".node_monitor_context"))
        {
            ids.insert(id.to_string());
        } else if e.file_type().is_ok_and(|t| t.is_dir()) {
            ids.insert(name.to_string());
        }
    }
    let older = |p: &Path| {
        std::fs::symlink_metadata(p)
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|age| age > min_age)
    };
    for id in ids {
        let state = node_dir.join(format!("iox2_{id}.node_monitor"));
        let context = node_dir.join(format!("iox2_{id}.node_monitor_context"));
        let details = node_dir.join(&id);
        if state.exists() {
            continue;
        }
        // Young remains are those of a node being created now, unless the
        // process the details name (`process = PID`) is gone: a dead
        // process creates nothing, so its remains go at once (a child killed
        // in its first milliseconds, near the end of a run). The PID is of
        // the creator's PID namespace: a process in another namespace
        // sharing this folder could look gone for the milliseconds its node
        // takes to create, so a node with a state file is never touched.
        let creator_gone = || creator_pid(&details).is_some_and(|pid| !process_alive(pid));
        let remains = match std::fs::metadata(&context) {
            Ok(m) => m.permissions().mode() & 0o777 == 0o200 && (older(&context) || creator_gone()),
            Err(_) => older(&details) || creator_gone(),
        };
        if !remains {
            continue;
        }
        tracing::debug!(node = %id, "removing a node whose process died while creating it");
        let _ = std::fs::remove_file(&context);
        let _ = std::fs::remove_file(node_dir.join(format!("iox2_{id}.node_monitor_owner_lock")));
        let _ = std::fs::remove_dir_all(&details);
    }
}

/// The process that created a node, from the `process = PID` line of its
/// `iox2_node.details` (in the node's folder `details`).
fn creator_pid(details: &Path) -> Option<i32> {
    let text = std::fs::read_to_string(details.join("iox2_node.details")).ok()?;
    text.lines()
        .find_map(|l| l.strip_prefix("process = "))
        .and_then(|n| n.trim().parse().ok())
}

/// Whether process `pid` exists (a zombie counts: it is not reaped yet).
fn process_alive(pid: i32) -> bool {
    if pid <= 0 {
        return true;
    }
    // SAFETY: signal 0 only checks that the process exists and may be
    // signalled; nothing is sent.
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() != Some(libc::ESRCH)
}

/// Whether any iceoryx2 node (alive or not) is registered on this machine.
pub fn any_nodes_left() -> bool {
    let mut any = false;
    let _ = Node::<Svc>::list(Config::global_config(), |_| {
        any = true;
        CallbackProgression::Stop
    });
    any
}

/// Once no iceoryx2 node is left on the machine, removes iceoryx2's last
/// file in /dev/shm: the global management segment (a node counter) that it
/// otherwise keeps for the next participant.
pub fn remove_global_segment_if_unused() {
    if any_nodes_left() {
        return;
    }
    // SAFETY: no node exists, so no process uses the segment; one starting
    // right now creates it anew.
    let _ =
        unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Svc>(Config::global_config()) };
}

/// The two services of one edge.
pub struct EdgeService {
    /// The spec it was opened with.
    pub spec: ServiceSpec,
    /// Publish-subscribe of byte slices.
    pub pubsub: publish_subscribe::PortFactory<Svc, [u8], ShmHeader>,
    /// Wake-ups.
    pub event: event::PortFactory<Svc>,
    /// Raised in this process when its producing port here has sent end of
    /// stream and closed: a reader connecting after that (a restarted
    /// child) would never see the marker, so the supervisor stands in.
    pub producer_ended: AtomicBool,
}

impl EdgeService {
    /// Opens (or creates) both services of `spec`.
    pub fn open(node: &Node<Svc>, spec: &ServiceSpec) -> Result<EdgeService, TransportError> {
        let name = ServiceName::new(&spec.name).map_err(|e| {
            TransportError::iox(
                TransportOp::OpenService,
                format!("service name {:?}", spec.name),
                e,
            )
        })?;
        let pubsub = node
            .service_builder(&name)
            .publish_subscribe::<[u8]>()
            .user_header::<ShmHeader>()
            .max_publishers(2)
            .max_subscribers(spec.readers.max(1))
            .max_nodes(spec.readers + 3)
            .history_size(0)
            .subscriber_max_buffer_size(spec.depth.max(1))
            .subscriber_max_borrowed_samples(spec.in_flight.max(1))
            .enable_safe_overflow(spec.safe_overflow)
            .open_or_create()
            .map_err(|e| {
                TransportError::iox(
                    TransportOp::OpenService,
                    format!("cannot open service {:?}", spec.name),
                    e,
                )
            })?;
        let event = node
            .service_builder(&name)
            .event()
            .max_notifiers(4)
            .max_listeners(spec.readers.max(1) + 1)
            .max_nodes(spec.readers + 3)
            .open_or_create()
            .map_err(|e| {
                TransportError::iox(
                    TransportOp::OpenService,
                    format!("cannot open event service {:?}", spec.name),
                    e,
                )
            })?;
        Ok(EdgeService {
            spec: spec.clone(),
            pubsub,
            event,
            producer_ended: AtomicBool::new(false),
        })
    }

    /// Subscribers connected now.
    pub fn subscribers(&self) -> usize {
        self.pubsub.dynamic_config().number_of_subscribers()
    }

    /// Readers ready: a reader listens only once it has connected to the
    /// publisher (see [`ShmSubscriber::new`]).
    pub fn ready_readers(&self) -> usize {
        self.event.dynamic_config().number_of_listeners()
    }

    /// Publishers now (the producer, and the supervisor's stand-in).
    pub fn publishers(&self) -> usize {
        self.pubsub.dynamic_config().number_of_publishers()
    }

    /// Waits until `n` readers are ready to receive, at most `timeout`.
    /// Until then a sample to a full reader would be discarded, not wait.
    pub fn wait_for_readers(&self, n: usize, timeout: Duration) -> bool {
        self.wait_for_readers_unless(n, timeout, || false)
    }

    /// As [`EdgeService::wait_for_readers`], giving up early once
    /// `give_up` says so (the run is stopping: a reader that died before it
    /// connected will not come).
    pub fn wait_for_readers_unless(
        &self,
        n: usize,
        timeout: Duration,
        give_up: impl Fn() -> bool,
    ) -> bool {
        let t0 = Instant::now();
        while self.ready_readers() < n {
            if t0.elapsed() > timeout || give_up() {
                return false;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        true
    }
}

/// Raised in a child told to finish now (the supervisor's drain timeout):
/// a publisher waiting on a full reader gives that reader's sample up
/// instead of waiting on, so the node can run its stop and end.
pub static FINISHING: AtomicBool = AtomicBool::new(false);

/// A loaned, writable sample.
pub type Loan = SampleMut<Svc, [u8], ShmHeader>;
/// A received sample.
pub type Received = Sample<Svc, [u8], ShmHeader>;

/// The producing end of an edge.
pub struct ShmPublisher {
    publisher: Publisher<Svc, [u8], ShmHeader>,
    notifier: Notifier<Svc>,
    /// Whether readers sleep until notified (`false`: every reader spins).
    notify: bool,
    schema_hash: u64,
    edge_seq: u64,
    /// Samples sent.
    pub sent: Arc<AtomicU64>,
    /// Time spent waiting for full readers (`block`), nanoseconds.
    pub blocked_ns: Arc<AtomicU64>,
    blocking_now: Arc<AtomicU64>,
}

impl ShmPublisher {
    /// A publisher on `service` for messages of the schema with fingerprint
    /// `schema_hash`; `notify` wakes sleeping readers after each send.
    pub fn new(
        service: &EdgeService,
        schema_hash: u64,
        notify: bool,
    ) -> Result<Self, TransportError> {
        Self::with_max_len(service, service.spec.slot_bytes, schema_hash, notify)
    }

    /// As [`ShmPublisher::new`], with samples of at most `max_len` bytes
    /// (the supervisor's end-of-stream stand-in needs almost none).
    pub fn with_max_len(
        service: &EdgeService,
        max_len: usize,
        schema_hash: u64,
        notify: bool,
    ) -> Result<Self, TransportError> {
        Self::build(service, max_len, schema_hash, notify, true)
    }

    /// The supervisor's stand-in for a producer that died for good: it
    /// only ever sends end of stream, and never waits on a full reader (the
    /// marker is sent again until every reader has taken it, see
    /// [`EdgeService::subscribers`]).
    pub fn stand_in(service: &EdgeService, schema_hash: u64) -> Result<Self, TransportError> {
        Self::build(service, 1, schema_hash, true, false)
    }

    fn build(
        service: &EdgeService,
        max_len: usize,
        schema_hash: u64,
        notify: bool,
        wait_for_readers: bool,
    ) -> Result<Self, TransportError> {
        let blocking_now = Arc::new(AtomicU64::new(0));
        let waiting = blocking_now.clone();
        let strategy = if wait_for_readers {
            BackpressureStrategy::RetryUntilDelivered
        } else {
            BackpressureStrategy::DiscardData
        };
        let publisher = service
            .pubsub
            .publisher_builder()
            .initial_max_slice_len(max_len.max(1))
            .max_loaned_samples(service.spec.loans.max(1))
            .backpressure_strategy(strategy)
            .set_backpressure_handler(move |info: &BackpressureInfo| {
                if !wait_for_readers {
                    return BackpressureAction::DiscardData;
                }
                if FINISHING.load(Ordering::Relaxed) {
                    // Told to finish: this reader does not get the sample.
                    return BackpressureAction::DiscardData;
                }
                waiting.store(info.elapsed_time.as_nanos() as u64, Ordering::Relaxed);
                BackpressureAction::Retry
            })
            .create()
            .map_err(|e| {
                TransportError::iox(
                    TransportOp::CreatePublisher,
                    format!("cannot create a publisher on {:?}", service.spec.name),
                    e,
                )
            })?;
        let notifier = service.event.notifier_builder().create().map_err(|e| {
            TransportError::iox(
                TransportOp::CreatePublisher,
                format!("cannot create a notifier on {:?}", service.spec.name),
                e,
            )
        })?;
        Ok(ShmPublisher {
            publisher,
            notifier,
            notify,
            schema_hash,
            edge_seq: 0,
            sent: Arc::new(AtomicU64::new(0)),
            blocked_ns: Arc::new(AtomicU64::new(0)),
            blocking_now,
        })
    }

    /// Lends a sample of `len` bytes, written in place by the producer.
    pub fn loan(&self, len: usize) -> Result<Loan, TransportError> {
        let sample = self.publisher.loan_slice_uninit(len).map_err(|e| {
            TransportError::iox(
                TransportOp::Loan,
                format!("cannot loan {len} bytes of shared memory"),
                e,
            )
        })?;
        // SAFETY: the slice lies in a shared-memory segment mapped from a
        // file: its bytes are initialised (zero pages, or an earlier
        // sample's bytes), never uninitialised memory of the Rust heap. The
        // producer overwrites what it sends, as with pooled buffers.
        Ok(unsafe { sample.assume_init() })
    }

    /// Publishes a filled sample with the message header, origin time (see
    /// [`ShmHeader::origin_ns`]) and layout.
    pub fn publish(
        &mut self,
        mut sample: Loan,
        header: &MessageHeader,
        origin_ns: Option<u64>,
        layout: &MessageLayout,
    ) -> Result<(), TransportError> {
        let h = sample.user_header_mut();
        *h = ShmHeader::empty(self.schema_hash);
        h.describe(header, origin_ns, layout)?;
        self.send(sample)
    }

    fn send(&mut self, mut sample: Loan) -> Result<(), TransportError> {
        sample.user_header_mut().edge_seq = self.edge_seq;
        self.edge_seq += 1;
        let r = sample.send();
        let blocked = self.blocking_now.swap(0, Ordering::Relaxed);
        if blocked > 0 {
            self.blocked_ns.fetch_add(blocked, Ordering::Relaxed);
        }
        r.map_err(|e| TransportError::iox(TransportOp::Publish, "cannot publish", e))?;
        self.sent.fetch_add(1, Ordering::Relaxed);
        if self.notify {
            let _ = self.notifier.notify();
        }
        Ok(())
    }

    /// Publishes the end-of-stream marker (and always wakes readers).
    pub fn send_eos(&mut self) -> Result<(), TransportError> {
        let sample = self.loan(0)?;
        let mut sample = sample;
        let h = sample.user_header_mut();
        *h = ShmHeader::empty(self.schema_hash);
        h.flags = FLAG_EOS;
        sample.user_header_mut().edge_seq = self.edge_seq;
        sample
            .send()
            .map_err(|e| TransportError::iox(TransportOp::Publish, "cannot publish", e))?;
        let _ = self.notifier.notify();
        Ok(())
    }
}

/// The consuming end of an edge.
pub struct ShmSubscriber {
    subscriber: Subscriber<Svc, [u8], ShmHeader>,
    listener: Listener<Svc>,
    spin: bool,
}

/// How long a sleeping reader waits before it looks at `keep_going` again.
pub const POLL: Duration = Duration::from_millis(50);

impl ShmSubscriber {
    /// A subscriber with a buffer of `depth` samples; `spin` busy-polls
    /// instead of sleeping on the event service.
    ///
    /// A publisher's blocking send waits on a full reader only once the
    /// reader has connected its end, which happens when it looks for
    /// samples. So this waits (up to `timeout`) for the publisher, connects,
    /// and only then creates the listener that producers count as a ready
    /// reader ([`EdgeService::wait_for_readers`]).
    pub fn new(
        service: &EdgeService,
        depth: usize,
        spin: bool,
        timeout: Duration,
    ) -> Result<Self, TransportError> {
        let subscriber = service
            .pubsub
            .subscriber_builder()
            .buffer_size(depth.max(1))
            .create()
            .map_err(|e| {
                TransportError::iox(
                    TransportOp::Subscribe,
                    format!("cannot subscribe to {:?}", service.spec.name),
                    e,
                )
            })?;
        let t0 = Instant::now();
        while service.publishers() == 0 && t0.elapsed() < timeout {
            std::thread::sleep(Duration::from_millis(1));
        }
        subscriber.has_samples().map_err(|e| {
            TransportError::iox(
                TransportOp::Subscribe,
                format!("cannot connect to {:?}", service.spec.name),
                e,
            )
        })?;
        let listener = service.event.listener_builder().create().map_err(|e| {
            TransportError::iox(
                TransportOp::Subscribe,
                format!("cannot listen on {:?}", service.spec.name),
                e,
            )
        })?;
        Ok(ShmSubscriber {
            subscriber,
            listener,
            spin,
        })
    }

    /// Receives samples until `on_sample` breaks or `keep_going` says no
    /// (asked between samples and at least every [`POLL`]). Sleeps in a
    /// WaitSet on the event service unless spinning.
    pub fn receive_loop(
        &self,
        mut keep_going: impl FnMut() -> bool,
        mut on_sample: impl FnMut(Received) -> ControlFlow<()>,
    ) -> Result<(), TransportError> {
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(|e| TransportError::iox(TransportOp::Wait, "cannot create a waitset", e))?;
        let _guard = if self.spin {
            None
        } else {
            Some(waitset.attach_notification(&self.listener).map_err(|e| {
                TransportError::iox(TransportOp::Wait, "cannot attach to the waitset", e)
            })?)
        };
        let mut spins = 0u32;
        loop {
            loop {
                match self.subscriber.receive() {
                    Ok(Some(sample)) => {
                        if on_sample(sample).is_break() {
                            return Ok(());
                        }
                    }
                    Ok(None) => break,
                    Err(e) => {
                        return Err(TransportError::iox(
                            TransportOp::Receive,
                            "cannot receive",
                            e,
                        ));
                    }
                }
            }
            if self.spin {
                spins = spins.wrapping_add(1);
                if spins.is_multiple_of(1 << 16) && !keep_going() {
                    return Ok(());
                }
                std::hint::spin_loop();
                continue;
            }
            if !keep_going() {
                return Ok(());
            }
            waitset
                .wait_and_process_once_with_timeout(
                    |_| {
                        let _ = self.listener.try_wait(|_| {});
                        CallbackProgression::Continue
                    },
                    POLL,
                )
                .map_err(|e| TransportError::iox(TransportOp::Wait, "waitset", e))?;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    fn context(dir: &Path, id: &str, mode: u32, age: Duration) {
        let p = dir.join(format!("iox2_{id}.node_monitor_context"));
        let f = std::fs::File::create(&p).unwrap();
        f.set_modified(std::time::SystemTime::now() - age).unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).unwrap();
        std::fs::create_dir(dir.join(id)).unwrap();
        std::fs::write(dir.join(id).join("iox2_node.details"), b"x").unwrap();
    }

    #[test]
    fn only_the_stale_remains_of_an_interrupted_node_creation_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let old = Duration::from_secs(60);
        context(d, "111", 0o200, old); // died while creating: removed
        context(d, "222", 0o200, Duration::ZERO); // being created now: kept
        context(d, "333", 0o600, old); // created: kept
        context(d, "444", 0o200, old); // state file beside it: kept
        std::fs::write(d.join("iox2_444.node_monitor"), b"").unwrap();
        // Details, no monitor yet: removed when old, kept when new.
        for (id, age) in [("555", old), ("666", Duration::ZERO)] {
            std::fs::create_dir(d.join(id)).unwrap();
            std::fs::write(d.join(id).join("iox2_node.details"), b"x").unwrap();
            std::fs::File::open(d.join(id))
                .unwrap()
                .set_modified(std::time::SystemTime::now() - age)
                .unwrap();
        }
        // Young remains whose creator is dead go at once; a live creator's
        // stay (this test process is alive; a reaped child is not).
        let mut dead = std::process::Command::new("true").spawn().unwrap();
        let dead_pid = dead.id();
        dead.wait().unwrap();
        for (id, pid) in [("777", dead_pid), ("888", std::process::id())] {
            std::fs::create_dir(d.join(id)).unwrap();
            std::fs::write(
                d.join(id).join("iox2_node.details"),
                format!("executable = \"radarflow\"\nprocess = {pid}\nname = \"rf-x\"\n"),
            )
            .unwrap();
        }
        remove_half_created_nodes(d, Duration::from_secs(10));
        let mut left: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(
            left,
            [
                "222",
                "333",
                "444",
                "666",
                "888",
                "iox2_222.node_monitor_context",
                "iox2_333.node_monitor_context",
                "iox2_444.node_monitor",
                "iox2_444.node_monitor_context",
            ]
        );
    }
}
