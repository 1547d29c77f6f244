//! The controller's iceoryx2 ports: sensor samples in, joint commands out, the operator's gait
//! requests (request-response) and the controller's status (publish-subscribe with history).
//!
//! Every service is opened with the settings of `ipc_schema::service_config`, which the Python
//! sim host uses too; the versioned type names make a peer built against another schema fail
//! here, at open, with both type names in the message.
//!
//! Ports of `ipc::Service` are single-threaded: create them on the thread that uses them.

use iceoryx2::config::Config as IoxConfig;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::server::Server;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;

use ipc_schema::services::ServiceNames;
use ipc_schema::{
    service_config, CommandSample, ControllerStatus, GaitReply, GaitRequest, SensorSample,
};

/// Why an IPC operation failed.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// The service-name prefix is invalid.
    #[error("invalid service prefix: {0}")]
    Prefix(#[from] ipc_schema::services::PrefixError),
    /// The iceoryx2 node could not be created.
    #[error("cannot create the iceoryx2 node: {0:?}")]
    Node(iceoryx2::node::NodeCreationFailure),
    /// The service exists with another payload type: the peer was built against another schema.
    #[error(
        "service {service}: schema mismatch: this process speaks {ours}, the service was created \
         with {theirs}; rebuild both sides from the same ipc_schema"
    )]
    SchemaMismatch {
        /// The service name.
        service: String,
        /// Our payload type name.
        ours: &'static str,
        /// The existing service's payload type name.
        theirs: String,
    },
    /// The service could not be opened or created for another reason.
    #[error("service {service}: cannot open or create: {reason}")]
    Service {
        /// The service name.
        service: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// A port could not be created.
    #[error("service {service}: cannot create a port: {reason}")]
    Port {
        /// The service name.
        service: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// The service does not exist (no peer has created it).
    #[error("service {service} does not exist: is a controller running with this prefix?")]
    Absent {
        /// The service name.
        service: String,
    },
}

/// Creates an iceoryx2 node with iceoryx2's own signal handling disabled (the daemon owns
/// SIGTERM/SIGINT), after removing what dead nodes (peers killed with SIGKILL) left behind.
/// Returns the node and the number of dead nodes cleaned.
pub fn create_node(name: &str) -> Result<(Node<ipc::Service>, usize), IpcError> {
    quiet_iceoryx_log();
    let cleaned = cleanup_dead_nodes();
    let node_name = NodeName::new(name).map_err(|e| IpcError::Service {
        service: name.to_string(),
        reason: format!("bad node name: {e:?}"),
    })?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(IpcError::Node)?;
    Ok((node, cleaned))
}

/// iceoryx2 logs at warning level by default (including "no config file was loaded", which is
/// the normal case here); keep it to errors unless `IOX2_LOG_LEVEL` asks for more.
pub fn quiet_iceoryx_log() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| set_log_level_from_env_or(LogLevel::Error));
}

/// Removes the stale resources of every dead node; returns how many were cleaned.
pub fn cleanup_dead_nodes() -> usize {
    let mut cleaned = 0;
    let _ = Node::<ipc::Service>::list(IoxConfig::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    cleaned
}

fn service_name(name: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(name).map_err(|e| IpcError::Service {
        service: name.to_string(),
        reason: format!("bad service name: {e:?}"),
    })
}

fn existing_payload_type(name: &ServiceName) -> Option<String> {
    let details = ipc::Service::details(
        name,
        IoxConfig::global_config(),
        MessagingPattern::PublishSubscribe,
    )
    .ok()??;
    Some(
        details
            .static_details
            .publish_subscribe()
            .message_type_details()
            .payload
            .type_name()
            .to_string(),
    )
}

type PubSub<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;

/// Opens (or creates) one of the sensor/command services with the shared settings.
pub fn open_stream<T>(
    node: &Node<ipc::Service>,
    name: &str,
    type_name: &'static str,
) -> Result<PubSub<T>, IpcError>
where
    T: core::fmt::Debug + ZeroCopySend + 'static,
{
    let sname = service_name(name)?;
    node.service_builder(&sname)
        .publish_subscribe::<T>()
        .max_publishers(service_config::MAX_PUBLISHERS as usize)
        .max_subscribers(service_config::MAX_SUBSCRIBERS as usize)
        .subscriber_max_buffer_size(service_config::SUBSCRIBER_BUFFER_SIZE as usize)
        .max_nodes(service_config::MAX_NODES as usize)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| open_error(e, name, &sname, type_name))
}

fn open_error(
    e: PublishSubscribeOpenOrCreateError,
    name: &str,
    sname: &ServiceName,
    ours: &'static str,
) -> IpcError {
    let text = format!("{e:?}");
    if text.contains("IncompatibleTypes") {
        if let Some(theirs) = existing_payload_type(sname) {
            return IpcError::SchemaMismatch {
                service: name.to_string(),
                ours,
                theirs,
            };
        }
    }
    IpcError::Service {
        service: name.to_string(),
        reason: text,
    }
}

const STATUS_MAX_SUBSCRIBERS: usize = 8;

fn open_status(
    node: &Node<ipc::Service>,
    name: &str,
    create: bool,
) -> Result<PubSub<ControllerStatus>, IpcError> {
    let sname = service_name(name)?;
    let b = node
        .service_builder(&sname)
        .publish_subscribe::<ControllerStatus>()
        .max_publishers(1)
        .max_subscribers(STATUS_MAX_SUBSCRIBERS)
        .history_size(1)
        .subscriber_max_buffer_size(1)
        .enable_safe_overflow(true);
    if create {
        b.open_or_create()
            .map_err(|e| open_error(e, name, &sname, ControllerStatus::TYPE_NAME))
    } else {
        b.open().map_err(|e| {
            let text = format!("{e:?}");
            if text.contains("DoesNotExist") {
                IpcError::Absent {
                    service: name.to_string(),
                }
            } else {
                IpcError::Service {
                    service: name.to_string(),
                    reason: text,
                }
            }
        })
    }
}

/// How often an operator's request looks for the controller's answer: it serves requests every
/// 10 ms and publishes its status every 20 ms, so a millisecond adds little to either wait.
const OPERATOR_POLL: std::time::Duration = std::time::Duration::from_millis(1);

type GaitServer = Server<ipc::Service, GaitRequest, (), GaitReply, ()>;

/// A received sensor sample, in the publisher's shared memory.
pub type SensorFrame = iceoryx2::sample::Sample<ipc::Service, SensorSample, ()>;
/// A command sample loaned from the command publisher's shared memory.
pub type CommandLoan = iceoryx2::sample_mut::SampleMut<ipc::Service, CommandSample, ()>;

/// What the control loop needs of its ports: sensor samples read in place, command samples
/// loaned and filled in place, the operator's requests and the status. [`ControllerPorts`] is
/// the iceoryx2 one; a test can script its own (samples with gaps, on a fake clock). Every call
/// is made inside the tick, so an implementation must not allocate, lock or block.
pub trait LoopPort {
    /// A received sensor sample, borrowed until dropped.
    type Sensor: core::ops::Deref<Target = SensorSample>;
    /// A loaned command sample, sent by [`LoopPort::send_command`].
    type Command: core::ops::DerefMut<Target = CommandSample>;
    /// The next sensor sample, if one is there (oldest first).
    fn receive_sensor(&self) -> Option<Self::Sensor>;
    /// The next command sample to fill, zeroed; `None` if none can be had now.
    fn loan_command(&self) -> Option<Self::Command>;
    /// Sends a filled command; false if it was refused.
    fn send_command(&self, cmd: Self::Command) -> bool;
    /// Answers every pending gait request with `handle`; returns how many.
    fn serve_gait_requests(&self, handle: &mut dyn FnMut(&GaitRequest) -> GaitReply) -> usize;
    /// Publishes the status; false if it was refused.
    fn publish_status(&self, status: &ControllerStatus) -> bool;
    /// Whether the peer sends wake-ups after publishing a sample (lockstep, [`LockstepWake`]),
    /// so that a wait may block on them instead of polling. None by default.
    #[inline]
    fn peer_notifies(&self) -> bool {
        false
    }
    /// Blocks until the peer's wake-up (or `timeout`); true if woken.
    #[inline]
    fn wait_for_peer(&self, _timeout: std::time::Duration) -> bool {
        false
    }
    /// Wakes the peer after a command went out.
    #[inline]
    fn notify_peer(&self) {}
}

impl LoopPort for ControllerPorts {
    type Sensor = SensorFrame;
    type Command = CommandLoan;
    #[inline]
    fn receive_sensor(&self) -> Option<SensorFrame> {
        ControllerPorts::receive_sensor(self)
    }
    #[inline]
    fn loan_command(&self) -> Option<CommandLoan> {
        ControllerPorts::loan_command(self)
    }
    #[inline]
    fn send_command(&self, cmd: CommandLoan) -> bool {
        ControllerPorts::send_command(self, cmd)
    }
    fn serve_gait_requests(&self, handle: &mut dyn FnMut(&GaitRequest) -> GaitReply) -> usize {
        ControllerPorts::serve_gait_requests(self, handle)
    }
    fn publish_status(&self, status: &ControllerStatus) -> bool {
        ControllerPorts::publish_status(self, status)
    }
}

/// The controller's ports with the lockstep wake-ups: what a lockstep loop runs on.
pub struct LockstepPorts<'a> {
    /// The sample streams, the operator's requests and the status.
    pub ports: &'a ControllerPorts,
    /// The wake-ups beside the streams.
    pub wake: LockstepWake,
}

impl LoopPort for LockstepPorts<'_> {
    type Sensor = SensorFrame;
    type Command = CommandLoan;
    #[inline]
    fn receive_sensor(&self) -> Option<SensorFrame> {
        self.ports.receive_sensor()
    }
    #[inline]
    fn loan_command(&self) -> Option<CommandLoan> {
        self.ports.loan_command()
    }
    #[inline]
    fn send_command(&self, cmd: CommandLoan) -> bool {
        self.ports.send_command(cmd)
    }
    fn serve_gait_requests(&self, handle: &mut dyn FnMut(&GaitRequest) -> GaitReply) -> usize {
        self.ports.serve_gait_requests(handle)
    }
    fn publish_status(&self, status: &ControllerStatus) -> bool {
        self.ports.publish_status(status)
    }
    #[inline]
    fn peer_notifies(&self) -> bool {
        self.wake.peer_notifies()
    }
    #[inline]
    fn wait_for_peer(&self, timeout: std::time::Duration) -> bool {
        self.wake.wait(timeout)
    }
    #[inline]
    fn notify_peer(&self) {
        self.wake.notify();
    }
}

/// The controller's ports.
pub struct ControllerPorts {
    sensor: Subscriber<ipc::Service, SensorSample, ()>,
    command: Publisher<ipc::Service, CommandSample, ()>,
    status: Publisher<ipc::Service, ControllerStatus, ()>,
    gait: GaitServer,
    // Keep the services and the node alive as long as the ports.
    _services: (
        PubSub<SensorSample>,
        PubSub<CommandSample>,
        PubSub<ControllerStatus>,
    ),
    node: Node<ipc::Service>,
    names: ServiceNames,
    /// Dead nodes cleaned at start.
    pub cleaned_dead_nodes: usize,
}

impl ControllerPorts {
    /// Opens every port of the controller under `prefix`.
    pub fn open(prefix: &str) -> Result<Self, IpcError> {
        let names = ServiceNames::new(prefix)?;
        let (node, cleaned) = create_node("dmpwalk-controller")?;
        let sensor_svc =
            open_stream::<SensorSample>(&node, &names.sensor(), SensorSample::TYPE_NAME)?;
        let command_svc =
            open_stream::<CommandSample>(&node, &names.command(), CommandSample::TYPE_NAME)?;
        let status_svc = open_status(&node, &names.status(), true)?;
        let port_err = |service: String| {
            move |e: &dyn core::fmt::Debug| IpcError::Port {
                service,
                reason: format!("{e:?}"),
            }
        };
        let sensor = sensor_svc
            .subscriber_builder()
            .create()
            .map_err(|e| port_err(names.sensor())(&e))?;
        let command = command_svc
            .publisher_builder()
            .create()
            .map_err(|e| port_err(names.command())(&e))?;
        let status = status_svc
            .publisher_builder()
            .create()
            .map_err(|e| port_err(names.status())(&e))?;
        let gait_name = service_name(&names.gait())?;
        let gait_svc = node
            .service_builder(&gait_name)
            .request_response::<GaitRequest, GaitReply>()
            .max_clients(4)
            .max_servers(1)
            .open_or_create()
            .map_err(|e| IpcError::Service {
                service: names.gait(),
                reason: format!("{e:?}"),
            })?;
        let gait = gait_svc
            .server_builder()
            .create()
            .map_err(|e| port_err(names.gait())(&e))?;
        Ok(Self {
            sensor,
            command,
            status,
            gait,
            _services: (sensor_svc, command_svc, status_svc),
            node,
            names,
            cleaned_dead_nodes: cleaned,
        })
    }

    /// The lockstep wake-ups beside the sample streams (see [`LockstepWake`]).
    pub fn lockstep_wake(&self) -> Result<LockstepWake, IpcError> {
        LockstepWake::open(&self.node, &self.names.sensor(), &self.names.command())
    }

    /// The next sensor sample, read in place in shared memory (it goes back to the publisher
    /// when dropped); `None` when nothing new is there (or iceoryx2 refused). Allocation-free.
    #[inline]
    pub fn receive_sensor(&self) -> Option<SensorFrame> {
        self.sensor.receive().ok().flatten()
    }

    /// Loans the next command sample from shared memory, zeroed, to be filled in place; `None`
    /// if iceoryx2 has no free sample. Allocation-free.
    #[inline]
    pub fn loan_command(&self) -> Option<CommandLoan> {
        self.command
            .loan_uninit()
            .ok()
            .map(|s| s.write_payload(CommandSample::zeroed()))
    }

    /// Publishes a loaned command (no copy). Returns false if iceoryx2 refused.
    #[inline]
    pub fn send_command(&self, cmd: CommandLoan) -> bool {
        cmd.send().is_ok()
    }

    /// Publishes the status.
    pub fn publish_status(&self, status: &ControllerStatus) -> bool {
        self.status.send_copy(*status).is_ok()
    }

    /// Answers every pending gait request with `handle`. Returns how many were answered.
    pub fn serve_gait_requests(&self, mut handle: impl FnMut(&GaitRequest) -> GaitReply) -> usize {
        let mut n = 0;
        while let Ok(Some(active)) = self.gait.receive() {
            let reply = handle(active.payload());
            let _ = active.send_copy(reply);
            n += 1;
        }
        n
    }

    /// The node, e.g. to list or clean peers.
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }
}

/// Lockstep wake-ups: an iceoryx2 event service beside each sample stream, under the stream's
/// own name. The side that publishes a sample notifies; the side waiting for it blocks in the
/// kernel on its listener instead of polling, so a lockstep trial's two processes take turns
/// on one core rather than each holding one (the trial runner's pool then runs a trial per
/// core). Realtime pacing does not use them: it polls on its own clock.
///
/// A notification sent before the waiter blocks stays queued, so none is lost; a queued one
/// whose sample was already taken wakes the next wait early, which then looks again and waits
/// on. Allocation-free after [`LockstepWake::open`].
pub struct LockstepWake {
    listener: Listener<ipc::Service>,
    notifier: Notifier<ipc::Service>,
    /// The incoming stream's event service: who notifies on it.
    incoming: EventService,
    // Keep the outgoing event service alive as long as its notifier.
    _outgoing: EventService,
}

type EventService = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

impl LockstepWake {
    /// Listens on `incoming`'s event service and notifies on `outgoing`'s (each opened or
    /// created under the stream's name).
    pub fn open(
        node: &Node<ipc::Service>,
        incoming: &str,
        outgoing: &str,
    ) -> Result<Self, IpcError> {
        let open = |name: &str| {
            node.service_builder(&service_name(name)?)
                .event()
                .open_or_create()
                .map_err(|e| IpcError::Service {
                    service: format!("{name} (event)"),
                    reason: format!("{e:?}"),
                })
        };
        let (in_svc, out_svc) = (open(incoming)?, open(outgoing)?);
        let listener = in_svc
            .listener_builder()
            .create()
            .map_err(|e| IpcError::Port {
                service: format!("{incoming} (event)"),
                reason: format!("{e:?}"),
            })?;
        let notifier = out_svc
            .notifier_builder()
            .create()
            .map_err(|e| IpcError::Port {
                service: format!("{outgoing} (event)"),
                reason: format!("{e:?}"),
            })?;
        Ok(Self {
            listener,
            notifier,
            incoming: in_svc,
            _outgoing: out_svc,
        })
    }

    /// Whether the peer has a notifier on the incoming stream (one that sends no wake-ups, e.g.
    /// a test's stand-in, is polled for instead). A read of shared memory.
    #[inline]
    pub fn peer_notifies(&self) -> bool {
        use iceoryx2::service::port_factory::PortFactory as _;
        self.incoming.dynamic_config().number_of_notifiers() > 0
    }

    /// Blocks until the peer notifies (or one of its notifications is already queued) or
    /// `timeout` passes; true if woken by a notification. The kernel's timer granularity may
    /// lengthen the timeout (to a few milliseconds), never a wake-up.
    #[inline]
    pub fn wait(&self, timeout: std::time::Duration) -> bool {
        matches!(self.listener.timed_wait(|_| {}, timeout), Ok(n) if n > 0)
    }

    /// Tells the peer a sample is out. False if iceoryx2 refused.
    #[inline]
    pub fn notify(&self) -> bool {
        self.notifier.notify().is_ok()
    }
}

/// An operator's client: sends gait requests to a running controller and reads its status.
pub struct OperatorClient {
    node: Node<ipc::Service>,
    names: ServiceNames,
}

impl OperatorClient {
    /// A client for the controller under `prefix`.
    pub fn new(prefix: &str) -> Result<Self, IpcError> {
        let names = ServiceNames::new(prefix)?;
        let (node, _) = create_node("dmpwalk-operator")?;
        Ok(Self { node, names })
    }

    /// Sends `request` and waits up to `timeout` for the reply.
    pub fn request(
        &self,
        request: GaitRequest,
        timeout: std::time::Duration,
    ) -> Result<GaitReply, IpcError> {
        let name = self.names.gait();
        let sname = service_name(&name)?;
        let svc = self
            .node
            .service_builder(&sname)
            .request_response::<GaitRequest, GaitReply>()
            .max_clients(4)
            .max_servers(1)
            .open()
            .map_err(|e| {
                let text = format!("{e:?}");
                if text.contains("DoesNotExist") {
                    IpcError::Absent {
                        service: name.clone(),
                    }
                } else {
                    IpcError::Service {
                        service: name.clone(),
                        reason: text,
                    }
                }
            })?;
        let client = svc.client_builder().create().map_err(|e| IpcError::Port {
            service: name.clone(),
            reason: format!("{e:?}"),
        })?;
        let start = std::time::Instant::now();
        let pending = client.send_copy(request).map_err(|e| IpcError::Port {
            service: name.clone(),
            reason: format!("{e:?}"),
        })?;
        loop {
            if let Ok(Some(r)) = pending.receive() {
                return Ok(*r.payload());
            }
            if start.elapsed() > timeout {
                return Err(IpcError::Service {
                    service: name,
                    reason: format!(
                        "no reply within {} ms: is the controller's loop running?",
                        timeout.as_millis()
                    ),
                });
            }
            std::thread::sleep(OPERATOR_POLL);
        }
    }

    /// Reads the controller's latest status, waiting up to `timeout` for one.
    pub fn status(&self, timeout: std::time::Duration) -> Result<ControllerStatus, IpcError> {
        let sub = StatusSubscriber::open(&self.node, &self.names)?;
        let start = std::time::Instant::now();
        loop {
            if let Some(s) = sub.newest() {
                return Ok(s);
            }
            if start.elapsed() > timeout {
                return Err(IpcError::Absent {
                    service: self.names.status(),
                });
            }
            std::thread::sleep(OPERATOR_POLL);
        }
    }
}

/// What a refused request was refused for, in the controller's words: the field, its value
/// and the allowed range, or the state it was in and what would make the request possible.
pub fn refusal_text(kind: u32, reply: &ipc_schema::GaitReply) -> String {
    use dmpwalk_core::state::ControllerState as S;
    use ipc_schema::{gait_request_kind, refusal};
    if let Some(limit) = dmpwalk_core::gait::task::LimitError::from_reply(reply) {
        return limit.to_string();
    }
    if reply.reason != refusal::WRONG_STATE {
        return format!("unknown request kind {kind}");
    }
    let state = S::from_wire(reply.state);
    let name = ipc_schema::controller_state_name(reply.state);
    let when = match state {
        _ if kind == gait_request_kind::STOP => {
            "the robot is not walking, so there is nothing to stop".to_string()
        }
        Some(S::Waiting) => "no sensor sample has arrived yet: start the sim host (or the \
                             robot's interface) with the same service prefix; the robot then \
                             stands up"
            .to_string(),
        Some(S::StandUp) => "the robot is standing up: wait until `dmpwalk status` shows state \
                             stand (a few seconds)"
            .to_string(),
        Some(S::LinkLost | S::SafeStop) => "the controller is in a safe stop after a fault or a \
                                            gap in the sensor samples: once samples arrive \
                                            again the robot stands up, then it can walk"
            .to_string(),
        _ if kind == gait_request_kind::START => {
            "the walk could not be started from here: stop it, let the robot stand, then start"
                .to_string()
        }
        _ => format!("not possible in state {name}"),
    };
    let what = match kind {
        gait_request_kind::START => "start",
        gait_request_kind::STOP => "stop",
        _ => "the request",
    };
    format!("{what} is not possible in state {name}: {when}")
}

/// A subscriber of a running controller's status service (which the controller creates): what
/// `dmpwalk status`, the daemon's supervisor and the tests read.
pub struct StatusSubscriber {
    subscriber: Subscriber<ipc::Service, ControllerStatus, ()>,
    // Keeps the service alive as long as the port.
    _service: PubSub<ControllerStatus>,
}

impl StatusSubscriber {
    /// Opens the status service of `names` on `node`; [`IpcError::Absent`] while no controller
    /// has created it.
    pub fn open(node: &Node<ipc::Service>, names: &ServiceNames) -> Result<Self, IpcError> {
        let name = names.status();
        let service = open_status(node, &name, false)?;
        let subscriber = service
            .subscriber_builder()
            .create()
            .map_err(|e| IpcError::Port {
                service: name,
                reason: format!("{e:?}"),
            })?;
        Ok(Self {
            subscriber,
            _service: service,
        })
    }

    /// The newest status received since the last call, if any (older ones are skipped).
    pub fn newest(&self) -> Option<ControllerStatus> {
        let mut last = None;
        while let Ok(Some(s)) = self.subscriber.receive() {
            last = Some(*s);
        }
        last
    }
}
