//! The services of a run, over iceoryx2 shared memory, under `{domain}/…`. Every process opens
//! them through this module, so their settings are identical everywhere: latest-value buffers
//! on the control path (a full buffer drops its oldest sample) and an event service beside each
//! data service to wake a waiting peer.

use std::fmt::Debug;
use std::time::Duration;

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::reader::{EntryHandle, Reader};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::writer::{EntryHandleMut, Writer};
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::service::port_factory::{blackboard, event, publish_subscribe};
use robovln_config::IpcConfig;

use crate::clock::{Clock, MonotonicClock};

/// Processes talk over POSIX shared memory.
pub type Svc = ipc::Service;
/// A data service's ports factory.
pub type Topic<T> = publish_subscribe::PortFactory<Svc, T, ()>;
/// A received sample.
pub type Received<T> = Sample<Svc, T, ()>;

/// Why a service could not be opened or used; names the service.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// Creating or opening a node, service or port failed.
    #[error("{service}: {message}")]
    Setup {
        /// The service (or node) at fault.
        service: String,
        /// What iceoryx2 said.
        message: String,
    },
    /// A peer did not answer in time.
    #[error("{service}: no answer within {timeout_ms} ms (is the peer still running?)")]
    Timeout {
        /// The service waited on.
        service: String,
        /// How long [ms].
        timeout_ms: u64,
    },
    /// Sending or receiving failed.
    #[error("{service}: {message}")]
    Transfer {
        /// The service.
        service: String,
        /// What iceoryx2 said.
        message: String,
    },
}

fn setup(service: &str, e: impl std::fmt::Debug) -> IpcError {
    IpcError::Setup {
        service: service.to_owned(),
        message: format!("{e:?}"),
    }
}

/// One process's (or thread's) attachment to a run's domain.
#[derive(Debug)]
pub struct Domain {
    node: Node<Svc>,
    prefix: String,
    cfg: IpcConfig,
}

impl Domain {
    /// Joins the domain as node `name`. The node leaves Ctrl-C to the supervisor: roles stop
    /// when their peers tell them, or when a wait times out.
    pub fn join(domain: &str, cfg: &IpcConfig, name: &str) -> Result<Self, IpcError> {
        // iceoryx2 logs to stdout on its own; only its errors are worth a user's attention
        // (IOX2_LOG_LEVEL overrides).
        set_log_level_from_env_or(LogLevel::Error);
        let node_name: NodeName = name.try_into().map_err(|e| setup(name, e))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(|e| setup(name, e))?;
        Ok(Self {
            node,
            prefix: domain.to_owned(),
            cfg: cfg.clone(),
        })
    }

    /// Releases what crashed processes left behind (their ports on every service), so that a
    /// killed peer stops counting as connected. Cheap when there are none.
    pub fn clean_up_dead_peers(&self) {
        let _ = self.node.try_cleanup_dead_nodes();
    }

    /// The full name of a service of the domain.
    pub fn service_name(&self, topic: &str) -> String {
        format!("{}/{topic}", self.prefix)
    }

    /// A data service.
    pub fn topic<T: Debug + ZeroCopySend>(&self, topic: &str) -> Result<Topic<T>, IpcError> {
        let full = self.service_name(topic);
        let name: ServiceName = full.as_str().try_into().map_err(|e| setup(&full, e))?;
        self.node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .enable_safe_overflow(true)
            .history_size(1)
            .subscriber_max_buffer_size(self.cfg.subscriber_buffer.max(1) as usize)
            .max_subscribers(self.cfg.max_subscribers as usize)
            .max_publishers(2)
            .max_nodes(self.cfg.max_nodes as usize)
            .open_or_create()
            .map_err(|e| setup(&full, e))
    }

    /// An event service.
    pub fn event(&self, topic: &str) -> Result<event::PortFactory<Svc>, IpcError> {
        let full = self.service_name(topic);
        let name: ServiceName = full.as_str().try_into().map_err(|e| setup(&full, e))?;
        self.node
            .service_builder(&name)
            .event()
            .max_nodes(self.cfg.max_nodes as usize)
            .max_listeners(self.cfg.max_subscribers as usize)
            .max_notifiers(self.cfg.max_subscribers as usize)
            .open_or_create()
            .map_err(|e| setup(&full, e))
    }

    /// The notifier on `topic/ready`, which wakes the readers of `topic`.
    fn ready_notifier(&self, topic: &str) -> Result<Notifier<Svc>, IpcError> {
        let ready = format!("{topic}/ready");
        self.event(&ready)?
            .notifier_builder()
            .create()
            .map_err(|e| setup(&self.service_name(&ready), e))
    }

    /// The listener on `topic/ready`, which a reader of `topic` sleeps on.
    fn ready_listener(&self, topic: &str) -> Result<Listener<Svc>, IpcError> {
        let ready = format!("{topic}/ready");
        self.event(&ready)?
            .listener_builder()
            .create()
            .map_err(|e| setup(&self.service_name(&ready), e))
    }

    /// A publisher on `topic` and a notifier on `topic/ready`.
    pub fn sender<T: Debug + ZeroCopySend>(&self, topic: &str) -> Result<Sender<T>, IpcError> {
        let service = self.topic::<T>(topic)?;
        let publisher = service
            .publisher_builder()
            .create()
            .map_err(|e| setup(&self.service_name(topic), e))?;
        let notifier = self.ready_notifier(topic)?;
        Ok(Sender {
            name: self.service_name(topic),
            service,
            publisher,
            notifier,
        })
    }

    /// A subscriber on `topic` and a listener on `topic/ready`.
    pub fn receiver<T: Debug + ZeroCopySend>(&self, topic: &str) -> Result<Receiver<T>, IpcError> {
        let service = self.topic::<T>(topic)?;
        let subscriber = service
            .subscriber_builder()
            .create()
            .map_err(|e| setup(&self.service_name(topic), e))?;
        let listener = self.ready_listener(topic)?;
        Ok(Receiver {
            name: self.service_name(topic),
            service,
            subscriber,
            listener,
        })
    }
}

impl Domain {
    /// The writing end of a latest-value slot on `topic`, created here with `initial` in it:
    /// a blackboard of one entry. Writing a value is a store into shared memory, with no
    /// allocation, which is why the control loop's command travels this way: iceoryx2 0.10's
    /// publisher allocates a small handle for every sample it loans.
    pub fn latest_writer<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: &str,
        initial: T,
    ) -> Result<LatestWriter<T>, IpcError> {
        let full = self.service_name(topic);
        let name: ServiceName = full.as_str().try_into().map_err(|e| setup(&full, e))?;
        let service = self
            .node
            .service_builder(&name)
            .blackboard_creator::<u64>()
            .max_readers(self.cfg.max_subscribers as usize)
            .max_nodes(self.cfg.max_nodes as usize)
            .add::<T>(0, initial)
            .create()
            .map_err(|e| setup(&full, e))?;
        let writer = service
            .writer_builder()
            .create()
            .map_err(|e| setup(&full, e))?;
        let entry = writer.entry::<T>(&0).map_err(|e| setup(&full, e))?;
        let notifier = self.ready_notifier(topic)?;
        Ok(LatestWriter {
            name: full,
            entry,
            notifier,
            _writer: writer,
            _service: service,
        })
    }

    /// Opens the blackboard on `topic` once its writer has created it, waiting at most
    /// `timeout`; with the service's full name.
    fn open_blackboard(
        &self,
        topic: &str,
        timeout: Duration,
    ) -> Result<(String, blackboard::PortFactory<Svc, u64>), IpcError> {
        let full = self.service_name(topic);
        let name: ServiceName = full.as_str().try_into().map_err(|e| setup(&full, e))?;
        let mut service = None;
        wait_until(&full, timeout, || {
            service = self
                .node
                .service_builder(&name)
                .blackboard_opener::<u64>()
                .max_readers(self.cfg.max_subscribers as usize)
                .max_nodes(self.cfg.max_nodes as usize)
                .open()
                .ok();
            service.is_some()
        })?;
        let service = service.ok_or_else(|| setup(&full, "not created"))?;
        Ok((full, service))
    }

    /// The reading end of the latest-value slot on `topic`, once its writer has made it;
    /// waits for that at most `timeout`.
    pub fn latest_reader<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: &str,
        timeout: Duration,
    ) -> Result<LatestReader<T>, IpcError> {
        let (full, service) = self.open_blackboard(topic, timeout)?;
        let reader = service
            .reader_builder()
            .create()
            .map_err(|e| setup(&full, e))?;
        let entry = reader.entry::<T>(&0).map_err(|e| setup(&full, e))?;
        let listener = self.ready_listener(topic)?;
        Ok(LatestReader {
            name: full,
            entry,
            listener,
            _reader: reader,
            _service: service,
        })
    }
}

/// Slots in a tick ring: how far the recorder may fall behind the controller.
pub const RING_SLOTS: u64 = 1024;
/// Key of the ring's head (the count of records written).
const RING_HEAD: u64 = RING_SLOTS;

impl Domain {
    /// The writing end of a ring of `RING_SLOTS` records on `topic`, created here: a
    /// blackboard whose entries are the slots and a head counter, so writing a record is two
    /// stores into shared memory.
    pub fn ring_writer<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: &str,
        empty: T,
    ) -> Result<RingWriter<T>, IpcError> {
        let full = self.service_name(topic);
        let name: ServiceName = full.as_str().try_into().map_err(|e| setup(&full, e))?;
        let mut builder = self
            .node
            .service_builder(&name)
            .blackboard_creator::<u64>()
            .max_readers(self.cfg.max_subscribers as usize)
            .max_nodes(self.cfg.max_nodes as usize)
            .add::<u64>(RING_HEAD, 0);
        for k in 0..RING_SLOTS {
            builder = builder.add::<T>(k, empty);
        }
        let service = builder.create().map_err(|e| setup(&full, e))?;
        let writer = service
            .writer_builder()
            .create()
            .map_err(|e| setup(&full, e))?;
        let head = writer
            .entry::<u64>(&RING_HEAD)
            .map_err(|e| setup(&full, e))?;
        let slots = (0..RING_SLOTS)
            .map(|k| writer.entry::<T>(&k).map_err(|e| setup(&full, e)))
            .collect::<Result<Vec<_>, _>>()?;
        let notifier = self.ready_notifier(topic)?;
        Ok(RingWriter {
            name: full,
            head,
            slots,
            notifier,
            written: 0,
            _writer: writer,
            _service: service,
        })
    }

    /// The reading end of the ring on `topic`, once its writer has made it.
    pub fn ring_reader<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: &str,
        timeout: Duration,
    ) -> Result<RingReader<T>, IpcError> {
        let (full, service) = self.open_blackboard(topic, timeout)?;
        let reader = service
            .reader_builder()
            .create()
            .map_err(|e| setup(&full, e))?;
        let head = reader
            .entry::<u64>(&RING_HEAD)
            .map_err(|e| setup(&full, e))?;
        let slots = (0..RING_SLOTS)
            .map(|k| reader.entry::<T>(&k).map_err(|e| setup(&full, e)))
            .collect::<Result<Vec<_>, _>>()?;
        let listener = self.ready_listener(topic)?;
        Ok(RingReader {
            name: full,
            head,
            slots,
            listener,
            read: 0,
            dropped: 0,
            _reader: reader,
            _service: service,
        })
    }
}

/// The writing end of a ring.
pub struct RingWriter<T: Debug + ZeroCopySend + Copy + 'static> {
    name: String,
    head: EntryHandleMut<Svc, u64, u64>,
    slots: Vec<EntryHandleMut<Svc, u64, T>>,
    notifier: Notifier<Svc>,
    written: u64,
    _writer: Writer<Svc, u64>,
    _service: blackboard::PortFactory<Svc, u64>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Debug for RingWriter<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RingWriter")
            .field("name", &self.name)
            .field("written", &self.written)
            .finish()
    }
}

impl<T: Debug + ZeroCopySend + Copy + 'static> RingWriter<T> {
    /// Appends a record, overwriting the oldest, and wakes the reader; never blocks, never
    /// allocates.
    pub fn push(&mut self, value: T) -> Result<(), IpcError> {
        let slot = (self.written % RING_SLOTS) as usize;
        self.slots[slot].update_with_copy(value);
        self.written += 1;
        self.head.update_with_copy(self.written);
        self.notifier
            .notify()
            .map(|_| ())
            .map_err(|e| IpcError::Transfer {
                service: self.name.clone(),
                message: format!("{e:?}"),
            })
    }
}

/// The reading end of a ring.
pub struct RingReader<T: Debug + ZeroCopySend + Copy + 'static> {
    name: String,
    head: EntryHandle<Svc, u64, u64>,
    slots: Vec<EntryHandle<Svc, u64, T>>,
    listener: Listener<Svc>,
    read: u64,
    dropped: u64,
    _reader: Reader<Svc, u64>,
    _service: blackboard::PortFactory<Svc, u64>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Debug for RingReader<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RingReader")
            .field("name", &self.name)
            .field("read", &self.read)
            .finish()
    }
}

impl<T: Debug + ZeroCopySend + Copy + 'static> RingReader<T> {
    /// How many records have been written so far.
    pub fn head(&self) -> u64 {
        *self.head.get()
    }

    /// Every record written since the last call, oldest first; records overwritten before
    /// they were read are counted in [`RingReader::dropped`].
    pub fn drain(&mut self, each: impl FnMut(T)) {
        let head = self.head();
        self.drain_until(head, each);
    }

    /// [`RingReader::drain`] up to the `head` read earlier.
    pub fn drain_until(&mut self, head: u64, mut each: impl FnMut(T)) {
        if head.saturating_sub(self.read) > RING_SLOTS {
            let lost = head - self.read - RING_SLOTS;
            self.dropped += lost;
            self.read += lost;
        }
        while self.read < head {
            each(*self.slots[(self.read % RING_SLOTS) as usize].get());
            self.read += 1;
        }
    }

    /// Waits at most `timeout` for the writer to push.
    pub fn wait(&self, timeout: Duration) -> Result<(), IpcError> {
        sleep_on(&self.listener, &self.name, timeout)
    }

    /// Records lost because the reader fell more than the ring behind.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// The writing end of a latest-value slot.
pub struct LatestWriter<T: Debug + ZeroCopySend + Copy + 'static> {
    name: String,
    entry: EntryHandleMut<Svc, u64, T>,
    notifier: Notifier<Svc>,
    _writer: Writer<Svc, u64>,
    _service: blackboard::PortFactory<Svc, u64>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Debug for LatestWriter<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LatestWriter")
            .field("name", &self.name)
            .finish()
    }
}

impl<T: Debug + ZeroCopySend + Copy + 'static> LatestWriter<T> {
    /// Replaces the value and wakes the readers.
    pub fn write(&self, value: T) -> Result<(), IpcError> {
        self.entry.update_with_copy(value);
        self.notifier
            .notify()
            .map(|_| ())
            .map_err(|e| IpcError::Transfer {
                service: self.name.clone(),
                message: format!("{e:?}"),
            })
    }
}

/// The reading end of a latest-value slot.
pub struct LatestReader<T: Debug + ZeroCopySend + Copy + 'static> {
    name: String,
    entry: EntryHandle<Svc, u64, T>,
    listener: Listener<Svc>,
    _reader: Reader<Svc, u64>,
    _service: blackboard::PortFactory<Svc, u64>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Debug for LatestReader<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LatestReader")
            .field("name", &self.name)
            .finish()
    }
}

impl<T: Debug + ZeroCopySend + Copy + 'static> LatestReader<T> {
    /// The value now.
    pub fn get(&self) -> T {
        *self.entry.get()
    }

    /// The service's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Waits until the value is one `wanted` accepts, for at most `timeout`; woken by the
    /// writer's notifier.
    pub fn wait_for(
        &self,
        timeout: Duration,
        wanted: impl FnMut(&T) -> bool,
    ) -> Result<T, IpcError> {
        self.wait_within(timeout, wanted)?
            .ok_or_else(|| timed_out(&self.name, timeout))
    }

    /// As [`Self::wait_for`], with `None` when `timeout` runs out: a wait in slices that
    /// allocates nothing until it gives up, as the control loop's must.
    pub fn wait_within(
        &self,
        timeout: Duration,
        mut wanted: impl FnMut(&T) -> bool,
    ) -> Result<Option<T>, IpcError> {
        let clock = MonotonicClock;
        let deadline = clock.now_ns() + timeout.as_nanos() as u64;
        loop {
            let v = self.get();
            if wanted(&v) {
                return Ok(Some(v));
            }
            let now = clock.now_ns();
            if now >= deadline {
                return Ok(None);
            }
            let slice = Duration::from_nanos((deadline - now).min(50_000_000));
            sleep_on(&self.listener, &self.name, slice)?;
        }
    }
}

/// The sending end of a data service.
#[derive(Debug)]
pub struct Sender<T: Debug + ZeroCopySend + 'static> {
    name: String,
    service: Topic<T>,
    /// The publisher, for loaning samples to write in place.
    pub publisher: Publisher<Svc, T, ()>,
    notifier: Notifier<Svc>,
}

impl<T: Debug + ZeroCopySend + 'static> Sender<T> {
    /// Sends a copy of a small message and wakes the listeners.
    pub fn send(&self, value: T) -> Result<(), IpcError> {
        let sample = self.publisher.loan_uninit().map_err(|e| self.fail(e))?;
        sample
            .write_payload(value)
            .send()
            .map_err(|e| self.fail(e))?;
        self.notify()
    }

    /// Wakes the listeners, after a sample written in place was sent.
    pub fn notify(&self) -> Result<(), IpcError> {
        self.notifier.notify().map(|_| ()).map_err(|e| self.fail(e))
    }

    /// Subscribers connected now.
    pub fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// The service's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// A transfer error naming this service.
    pub fn fail(&self, e: impl std::fmt::Debug) -> IpcError {
        IpcError::Transfer {
            service: self.name.clone(),
            message: format!("{e:?}"),
        }
    }
}

/// The receiving end of a data service.
#[derive(Debug)]
pub struct Receiver<T: Debug + ZeroCopySend + 'static> {
    name: String,
    service: Topic<T>,
    subscriber: Subscriber<Svc, T, ()>,
    listener: Listener<Svc>,
}

impl<T: Debug + ZeroCopySend + 'static> Receiver<T> {
    /// Hands every sample waiting to `each`, oldest first.
    pub fn drain(&self, mut each: impl FnMut(&T)) -> Result<(), IpcError> {
        while let Some(s) = self.subscriber.receive().map_err(|e| self.fail(e))? {
            each(s.payload());
        }
        Ok(())
    }

    /// The newest sample waiting, if any; older ones are dropped.
    pub fn latest(&self) -> Result<Option<Received<T>>, IpcError> {
        let mut newest = None;
        loop {
            match self.subscriber.receive() {
                Ok(Some(s)) => newest = Some(s),
                Ok(None) => return Ok(newest),
                Err(e) => return Err(self.fail(e)),
            }
        }
    }

    /// Waits for the first sample that `wanted` accepts, dropping the others, for at most
    /// `timeout`. Woken by the sender's notifier, so waiting costs no polling.
    pub fn wait_for(
        &self,
        timeout: Duration,
        wanted: impl FnMut(&T) -> bool,
    ) -> Result<Received<T>, IpcError> {
        self.wait_within(timeout, wanted)?
            .ok_or_else(|| timed_out(&self.name, timeout))
    }

    /// As [`Self::wait_for`], with `None` when `timeout` runs out: a wait in slices that
    /// allocates nothing until it gives up, as the control loop's must.
    pub fn wait_within(
        &self,
        timeout: Duration,
        mut wanted: impl FnMut(&T) -> bool,
    ) -> Result<Option<Received<T>>, IpcError> {
        let clock = MonotonicClock;
        let deadline = clock.now_ns() + timeout.as_nanos() as u64;
        loop {
            while let Some(s) = self.subscriber.receive().map_err(|e| self.fail(e))? {
                if wanted(s.payload()) {
                    return Ok(Some(s));
                }
            }
            let now = clock.now_ns();
            if now >= deadline {
                return Ok(None);
            }
            // Bounded so that a missed wake-up costs at most this much.
            let slice = Duration::from_nanos((deadline - now).min(50_000_000));
            sleep_on(&self.listener, &self.name, slice)?;
        }
    }

    /// The service's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Publishers connected now.
    pub fn publishers(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }

    fn fail(&self, e: impl std::fmt::Debug) -> IpcError {
        IpcError::Transfer {
            service: self.name.clone(),
            message: format!("{e:?}"),
        }
    }
}

/// Sleeps on `listener` until a notification or `timeout`. A signal cutting the sleep short is
/// no failure: the caller looks up and decides, and Ctrl-C has set the run's stop flag.
fn sleep_on(listener: &Listener<Svc>, service: &str, timeout: Duration) -> Result<(), IpcError> {
    match listener.timed_wait(|_| {}, timeout) {
        Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
        Err(e) => Err(IpcError::Transfer {
            service: service.to_owned(),
            message: format!("{e:?}"),
        }),
    }
}

/// `service` gave no answer within `timeout`.
fn timed_out(service: &str, timeout: Duration) -> IpcError {
    IpcError::Timeout {
        service: service.to_owned(),
        timeout_ms: timeout.as_millis() as u64,
    }
}

/// Waits until `ready` holds, checking every millisecond, for at most `timeout`: the start-up
/// barrier that has every port connected before the first tick.
pub fn wait_until(
    what: &str,
    timeout: Duration,
    mut ready: impl FnMut() -> bool,
) -> Result<(), IpcError> {
    let clock = MonotonicClock;
    let deadline = clock.now_ns() + timeout.as_nanos() as u64;
    while !ready() {
        if clock.now_ns() >= deadline {
            return Err(timed_out(what, timeout));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(())
}
