//! Round trips of the loop's payload (a `CommandSample` out, a `SensorSample` back) between two
//! processes, in one run, over:
//! - iceoryx2, Rust ↔ Rust: this process opens the controller's own ports
//!   (`ipc::ControllerPorts`) and uses them as the loop does (the next command loaned before the
//!   wait and filled, the reply read in place), the echo peer is this executable started again
//!   as a second process; once against an echo that copies (`send_copy`), once against one that
//!   loans its next reply before it waits;
//! - the floor under the controller's ports: a minimal iceoryx2 ping-pong of the same payloads
//!   (`CommandSample` out, `SensorSample` back, services opened with the same settings), as
//!   iceoryx2's own benchmark is written: both sides `send_copy` and read in place, and both
//!   sides loaning their next sample before they wait;
//! - iceoryx2, Rust ↔ Python: the peer is the sim host's echo mode (`python -m sim_host --echo`),
//!   the same Python receive/send path as in simulation, with no physics;
//! - a Unix domain socket (datagrams) and UDP on loopback: the baseline a user would write by
//!   hand, with the same bytes (the `#[repr(C)]` structs copied in and out) and the same
//!   Rust echo peer;
//! - and, as the floor under any shared-memory transport on this machine, one cache line
//!   bounced between two threads on the two cores (an atomic counter, no payload).
//!
//! Method (as iceoryx2's own benchmarks): ping-pong, both sides busy-polling, each process pinned
//! to its own core (this one to CPU 0, the peer to CPU 1, when there are two); criterion times
//! batches of round trips with `iter_custom`, and the one-way latency is half the round trip.
//! After each criterion run, 20,000 individually timed round trips give the tail
//! (p50/p99/p99.9/max), written to `target/bench-results/ipc_round_trip.json`.
//!
//! Every peer is bounded: it exits on a quit message (or SIGTERM for the sim host), is killed if
//! it outlives its benchmark, dies with this process (`PR_SET_PDEATHSIG`), and exits by itself
//! after 60 s without a message. Each run uses its own iceoryx2 service prefix and socket paths.
//!
//! `cargo bench -p dmpwalk-benches --bench ipc`

use std::hint::black_box;
use std::io::ErrorKind;
use std::net::UdpSocket;
use std::os::unix::net::UnixDatagram;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use criterion::Criterion;
use dmpwalk_runtime::ipc::{create_node, open_stream, ControllerPorts};
use iceoryx2::prelude::ZeroCopySend;
use ipc_schema::services::ServiceNames;
use ipc_schema::{CommandSample, SensorSample, SCHEMA_VERSION};

/// Set in the peer's environment: which echo to run (`iceoryx2`, `uds`, `udp`).
const PEER_ENV: &str = "DMPWALK_BENCH_PEER";
/// The peer's argument: the service prefix, or the address to answer.
const PEER_ARG_ENV: &str = "DMPWALK_BENCH_PEER_ARG";
/// A command with this sequence number tells a Rust peer to exit.
const QUIT: u64 = u64::MAX;
/// A round trip that takes longer than this fails the benchmark (the peer is gone).
const REPLY_TIMEOUT: Duration = Duration::from_secs(2);
/// How long a peer may take to answer its first command (the Python one imports MuJoCo).
const CONNECT_TIMEOUT: Duration = Duration::from_secs(60);
/// A peer idle this long polls with 1 ms naps instead of spinning ...
const PEER_NAP_AFTER: Duration = Duration::from_secs(1);
/// ... and exits after this long.
const PEER_IDLE_EXIT: Duration = Duration::from_secs(60);
/// Round trips timed one by one for the tail percentiles ...
const TAIL_SAMPLES: usize = 20_000;
/// ... or fewer, if they take longer than this in all.
const TAIL_TIME: Duration = Duration::from_secs(10);
/// The cores of the benchmark process and of its peer.
const BENCH_CPU: usize = 0;
const PEER_CPU: usize = 1;

fn main() {
    if let Ok(kind) = std::env::var(PEER_ENV) {
        let arg = std::env::var(PEER_ARG_ENV).unwrap_or_default();
        peer_main(&kind, &arg);
        return;
    }
    let mut c = Criterion::default().configure_from_args();
    bench(&mut c);
    c.final_summary();
}

// ---------------------------------------------------------------------------------------------
// The payloads as bytes (for the sockets).

/// The two wire structs: `#[repr(C)]`, no padding (ipc_schema's tests check every offset), every
/// field an integer or a float, so every byte is initialised and every bit pattern is valid.
trait Wire: Copy {}
impl Wire for CommandSample {}
impl Wire for SensorSample {}

fn bytes_of<T: Wire>(v: &T) -> &[u8] {
    // SAFETY: see `Wire`: all `size_of::<T>()` bytes of `v` are initialised.
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), size_of::<T>()) }
}

/// Copies a datagram into `out` if it has exactly `T`'s size.
fn read_into<T: Wire>(buf: &[u8], out: &mut T) -> bool {
    if buf.len() != size_of::<T>() {
        return false;
    }
    // SAFETY: `buf` holds size_of::<T>() bytes, `out` is valid for as many, they do not overlap,
    // and any bit pattern is a valid `T` (see `Wire`).
    unsafe {
        std::ptr::copy_nonoverlapping(buf.as_ptr(), (out as *mut T).cast::<u8>(), size_of::<T>())
    };
    true
}

// ---------------------------------------------------------------------------------------------
// Process set-up.

fn pin_to(cpu: usize) -> bool {
    // SAFETY: cpu_set_t is plain data; sched_setaffinity only reads it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, size_of::<libc::cpu_set_t>(), &set) == 0
    }
}

/// Whether the benchmark and its peers run pinned to their own cores: decided once, before this
/// process pins itself (after which it sees one CPU only).
static PINNED: AtomicBool = AtomicBool::new(false);

fn two_cores() -> bool {
    std::thread::available_parallelism().is_ok_and(|n| n.get() >= 2)
}

/// Criterion's options that take a value (so that the value is not read as a filter).
const VALUED: [&str; 14] = [
    "--save-baseline",
    "--baseline",
    "--baseline-lenient",
    "--load-baseline",
    "--measurement-time",
    "--warm-up-time",
    "--sample-size",
    "--nresamples",
    "--noise-threshold",
    "--confidence-level",
    "--significance-level",
    "--profile-time",
    "--output-format",
    "--color",
];

/// Whether `name` is selected by the command line's filters (`cargo bench --bench ipc -- uds`);
/// every benchmark when there is none. Unselected transports are not set up at all.
fn selected(name: &str) -> bool {
    let mut filters = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if VALUED.contains(&a.as_str()) {
            args.next();
        } else if !a.starts_with('-') {
            filters.push(a);
        }
    }
    filters.is_empty() || filters.iter().any(|f| name.contains(f.as_str()))
}

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the benches crate is in the workspace")
        .to_path_buf()
}

/// `<target>/bench-results`, next to criterion's own output.
fn results_dir() -> PathBuf {
    // A bench executable lives in <target>/<profile>/deps/.
    let exe = std::env::current_exe().expect("own path");
    let target = exe
        .ancestors()
        .nth(3)
        .map(Path::to_path_buf)
        .unwrap_or_else(|| repo_root().join("target"));
    target.join("bench-results")
}

fn unique(tag: &str) -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() % 1_000_000_000);
    format!("bench-{tag}-{}-{t}", std::process::id())
}

/// A peer process of one benchmark; killed on drop if it is still running.
struct Peer {
    child: Child,
    what: String,
}

impl Peer {
    /// Starts `cmd` as a peer: pinned to its own core, killed if this process dies.
    fn spawn(mut cmd: Command, what: &str) -> Self {
        let pin = PINNED.load(Ordering::Relaxed);
        // SAFETY: between fork and exec only async-signal-safe calls (prctl, sched_setaffinity),
        // touching no memory of the parent.
        unsafe {
            cmd.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                if pin {
                    let mut set: libc::cpu_set_t = std::mem::zeroed();
                    libc::CPU_SET(PEER_CPU, &mut set);
                    libc::sched_setaffinity(0, size_of::<libc::cpu_set_t>(), &set);
                }
                Ok(())
            });
        }
        let child = cmd
            .stdin(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start the {what} peer: {e}"));
        Self {
            child,
            what: what.to_string(),
        }
    }

    /// This executable as the echo peer `kind` with `arg`.
    fn rust(kind: &str, arg: &str) -> Self {
        let mut cmd = Command::new(std::env::current_exe().expect("own path"));
        cmd.env(PEER_ENV, kind)
            .env(PEER_ARG_ENV, arg)
            .stdout(Stdio::null());
        Self::spawn(cmd, &format!("Rust {kind} echo"))
    }

    fn exited(&mut self) -> Option<String> {
        match self.child.try_wait() {
            Ok(Some(status)) => Some(status.to_string()),
            _ => None,
        }
    }

    /// Waits up to `grace` for the peer to exit (after a quit message or SIGTERM), then kills it.
    fn stop(mut self, sigterm: bool, grace: Duration) {
        if sigterm {
            // SAFETY: a signal to our own, not yet reaped, child.
            unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        }
        let t0 = Instant::now();
        while t0.elapsed() < grace {
            if self.exited().is_some() {
                return;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        eprintln!(
            "ipc bench: the {} peer did not exit within {grace:?}; killing it",
            self.what
        );
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
    }
}

// ---------------------------------------------------------------------------------------------
// The benchmark's side of each transport.

trait Transport {
    fn send(&mut self, cmd: &CommandSample);
    /// The sequence number of the next reply, if one is waiting: read in place where the
    /// transport can, else copied into `scratch`.
    fn try_recv(&mut self, scratch: &mut SensorSample) -> Option<u64>;
}

/// iceoryx2 through the controller's own ports, used as the loop uses them.
struct Iceoryx2 {
    ports: ControllerPorts,
    /// The next command's sample, loaned before the wait.
    next: Option<dmpwalk_runtime::ipc::CommandLoan>,
}

impl Iceoryx2 {
    fn new(ports: ControllerPorts) -> Self {
        let next = ports.loan_command();
        Self { ports, next }
    }
}

impl Transport for Iceoryx2 {
    #[inline]
    fn send(&mut self, cmd: &CommandSample) {
        let mut loan = self
            .next
            .take()
            .or_else(|| self.ports.loan_command())
            .expect("iceoryx2 loans a command sample");
        *loan = *cmd;
        assert!(self.ports.send_command(loan), "iceoryx2 refused a command");
        self.next = self.ports.loan_command();
    }
    #[inline]
    fn try_recv(&mut self, _scratch: &mut SensorSample) -> Option<u64> {
        self.ports.receive_sensor().map(|s| s.seq)
    }
}

type IoxPublisher<T> = iceoryx2::port::publisher::Publisher<iceoryx2::service::ipc::Service, T, ()>;
type IoxSubscriber<T> =
    iceoryx2::port::subscriber::Subscriber<iceoryx2::service::ipc::Service, T, ()>;
type IoxLoan<T> = iceoryx2::sample_mut::SampleMut<iceoryx2::service::ipc::Service, T, ()>;

/// A publisher that either copies each sample in (`send_copy`) or loans its next sample right
/// after each send, so that the loan is made while the other side answers.
struct Sender<T: core::fmt::Debug + ZeroCopySend + Wire + 'static> {
    publisher: IoxPublisher<T>,
    next: Option<IoxLoan<T>>,
    loan_ahead: bool,
}

impl<T: core::fmt::Debug + ZeroCopySend + Wire + 'static> Sender<T> {
    fn new(publisher: IoxPublisher<T>, loan_ahead: bool) -> Self {
        let mut s = Self {
            publisher,
            next: None,
            loan_ahead,
        };
        s.loan_next();
        s
    }
    #[inline]
    fn loan_next(&mut self) {
        if self.loan_ahead {
            self.next = self
                .publisher
                .loan_uninit()
                .ok()
                .map(|l| l.write_payload(zeroed_wire()));
        }
    }
    #[inline]
    fn send(&mut self, v: &T) -> bool {
        if !self.loan_ahead {
            return self.publisher.send_copy(*v).is_ok();
        }
        let Some(mut loan) = self.next.take() else {
            return false;
        };
        *loan = *v;
        let ok = loan.send().is_ok();
        self.loan_next();
        ok
    }
}

/// The all-zero value of a wire struct (see `Wire`).
fn zeroed_wire<T: Wire>() -> T {
    // SAFETY: all-zero is a valid value of every `Wire` struct (integers and floats only).
    unsafe { std::mem::zeroed() }
}

/// The floor: a minimal iceoryx2 ping-pong of the loop's payloads, replies read in place.
struct IceoryxFloor {
    sender: Sender<CommandSample>,
    sub: IoxSubscriber<SensorSample>,
    // Keep the node alive as long as the ports.
    _node: iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
}

impl IceoryxFloor {
    fn open(prefix: &str, loan_ahead: bool) -> Self {
        let names = ServiceNames::new(prefix).expect("a valid prefix");
        let (node, _) = create_node("dmpwalk-bench-floor").expect("node");
        let command =
            open_stream::<CommandSample>(&node, &names.command(), CommandSample::TYPE_NAME)
                .expect("command service");
        let sensor = open_stream::<SensorSample>(&node, &names.sensor(), SensorSample::TYPE_NAME)
            .expect("sensor service");
        let publisher = command.publisher_builder().create().expect("publisher");
        let sub = sensor.subscriber_builder().create().expect("subscriber");
        Self {
            sender: Sender::new(publisher, loan_ahead),
            sub,
            _node: node,
        }
    }
}

impl Transport for IceoryxFloor {
    #[inline]
    fn send(&mut self, cmd: &CommandSample) {
        assert!(self.sender.send(cmd), "iceoryx2 refused a command");
    }
    #[inline]
    fn try_recv(&mut self, _scratch: &mut SensorSample) -> Option<u64> {
        self.sub.receive().ok().flatten().map(|s| s.seq)
    }
}

/// A connected, non-blocking datagram socket (Unix or UDP) and a receive buffer.
struct Datagram<S> {
    socket: S,
    buf: [u8; 1024],
}

trait DatagramSocket {
    fn send_bytes(&self, b: &[u8]) -> std::io::Result<usize>;
    fn recv_bytes(&self, b: &mut [u8]) -> std::io::Result<usize>;
}

impl DatagramSocket for UnixDatagram {
    #[inline]
    fn send_bytes(&self, b: &[u8]) -> std::io::Result<usize> {
        self.send(b)
    }
    #[inline]
    fn recv_bytes(&self, b: &mut [u8]) -> std::io::Result<usize> {
        self.recv(b)
    }
}

impl DatagramSocket for UdpSocket {
    #[inline]
    fn send_bytes(&self, b: &[u8]) -> std::io::Result<usize> {
        self.send(b)
    }
    #[inline]
    fn recv_bytes(&self, b: &mut [u8]) -> std::io::Result<usize> {
        self.recv(b)
    }
}

impl<S: DatagramSocket> Datagram<S> {
    #[inline]
    fn recv_into<T: Wire>(&mut self, out: &mut T) -> bool {
        match self.socket.recv_bytes(&mut self.buf) {
            Ok(n) => read_into(&self.buf[..n], out),
            Err(e) if e.kind() == ErrorKind::WouldBlock => false,
            Err(e) => panic!("recv: {e}"),
        }
    }
    #[inline]
    fn send_from<T: Wire>(&mut self, v: &T) {
        let b = bytes_of(v);
        match self.socket.send_bytes(b) {
            Ok(n) if n == b.len() => {}
            Ok(n) => panic!("short datagram: {n} of {} bytes", b.len()),
            Err(e) => panic!("send: {e}"),
        }
    }
}

impl<S: DatagramSocket> Transport for Datagram<S> {
    #[inline]
    fn send(&mut self, cmd: &CommandSample) {
        self.send_from(cmd);
    }
    #[inline]
    fn try_recv(&mut self, scratch: &mut SensorSample) -> Option<u64> {
        self.recv_into(scratch).then_some(scratch.seq)
    }
}

/// One ping-pong: sends command `seq` and spins until the reply with `seq` arrives.
#[inline]
fn round_trip(t: &mut impl Transport, cmd: &mut CommandSample, reply: &mut SensorSample) {
    cmd.seq = cmd.seq.wrapping_add(1) % QUIT;
    t.send(cmd);
    let mut spins = 0u32;
    let mut since: Option<Instant> = None;
    loop {
        if t.try_recv(reply) == Some(cmd.seq) {
            return;
        }
        spins = spins.wrapping_add(1);
        if spins.is_multiple_of(1 << 14) {
            let t0 = *since.get_or_insert_with(Instant::now);
            assert!(
                t0.elapsed() < REPLY_TIMEOUT,
                "no reply to command {} within {REPLY_TIMEOUT:?}",
                cmd.seq
            );
        }
        std::hint::spin_loop();
    }
}

/// Sends commands until the peer answers one, then drains what else arrives.
fn connect(t: &mut impl Transport, peer: &mut Peer, cmd: &mut CommandSample) {
    let mut reply = SensorSample::zeroed();
    let t0 = Instant::now();
    'outer: loop {
        if let Some(how) = peer.exited() {
            panic!("the {} peer exited ({how}) before answering", peer.what);
        }
        assert!(
            t0.elapsed() < CONNECT_TIMEOUT,
            "the {} peer did not answer within {CONNECT_TIMEOUT:?}",
            peer.what
        );
        cmd.seq += 1;
        t.send(cmd);
        let sent = Instant::now();
        while sent.elapsed() < Duration::from_millis(2) {
            if t.try_recv(&mut reply) == Some(cmd.seq) {
                break 'outer;
            }
            std::thread::sleep(Duration::from_micros(50));
        }
    }
    std::thread::sleep(Duration::from_millis(20));
    while t.try_recv(&mut reply).is_some() {}
}

/// Round-trip times of `n` individually timed ping-pongs (ns; fewer if they take longer than
/// `TAIL_TIME`), sorted.
fn tail(t: &mut impl Transport, cmd: &mut CommandSample, n: usize) -> Vec<u64> {
    let mut reply = SensorSample::zeroed();
    let mut v = Vec::with_capacity(n);
    let start = Instant::now();
    for k in 0..n {
        if k % 1024 == 1023 && start.elapsed() > TAIL_TIME {
            break;
        }
        let t0 = Instant::now();
        round_trip(t, cmd, &mut reply);
        v.push(t0.elapsed().as_nanos() as u64);
    }
    v.sort_unstable();
    v
}

fn percentiles(v: &[u64]) -> serde_json::Value {
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    let mean = v.iter().sum::<u64>() as f64 / v.len() as f64;
    serde_json::json!({
        "samples": v.len(),
        "p50_ns": q(0.5),
        "p90_ns": q(0.9),
        "p99_ns": q(0.99),
        "p999_ns": q(0.999),
        "max_ns": v[v.len() - 1],
        "mean_ns": mean,
    })
}

/// Runs the criterion benchmark `name` and the tail pass over `t`; returns the tail figures.
fn measure(
    c: &mut Criterion,
    name: &str,
    t: &mut impl Transport,
    cmd: &mut CommandSample,
) -> serde_json::Value {
    let mut g = c.benchmark_group("ipc_round_trip");
    g.warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    g.bench_function(name, |b| {
        b.iter_custom(|iters| {
            let mut reply = SensorSample::zeroed();
            let t0 = Instant::now();
            for _ in 0..iters {
                round_trip(t, cmd, &mut reply);
            }
            let dt = t0.elapsed();
            black_box(&reply);
            dt
        })
    });
    g.finish();
    let v = tail(t, cmd, TAIL_SAMPLES);
    let p = percentiles(&v);
    println!(
        "ipc_round_trip/{name}: {} timed round trips: p50 {:.2} µs, p99 {:.2} µs, \
         p99.9 {:.2} µs, max {:.1} µs (one-way p50 {:.2} µs)",
        v.len(),
        p["p50_ns"].as_f64().unwrap_or(0.0) * 1e-3,
        p["p99_ns"].as_f64().unwrap_or(0.0) * 1e-3,
        p["p999_ns"].as_f64().unwrap_or(0.0) * 1e-3,
        p["max_ns"].as_f64().unwrap_or(0.0) * 1e-3,
        p["p50_ns"].as_f64().unwrap_or(0.0) * 0.5e-3,
    );
    p
}

fn command() -> CommandSample {
    let mut cmd = CommandSample::zeroed();
    cmd.schema_version = SCHEMA_VERSION;
    cmd.mode = ipc_schema::command_mode::ACTIVE;
    cmd.kp = [1000.0; 12];
    cmd.kd = [20.0; 12];
    cmd
}

fn quit(t: &mut impl Transport) {
    let mut cmd = command();
    cmd.seq = QUIT;
    t.send(&cmd);
}

/// The controller's ports against the echo `peer_kind` (`iceoryx2`: `send_copy`;
/// `iceoryx2_loan`: loans before it waits).
fn bench_iceoryx2_rust(c: &mut Criterion, name: &str, peer_kind: &str) -> serde_json::Value {
    let prefix = unique("iox");
    let mut t = Iceoryx2::new(ControllerPorts::open(&prefix).expect("the controller's ports open"));
    iceoryx2_ping_pong(c, name, peer_kind, &prefix, &mut t)
}

/// The minimal ping-pong of the same payloads, both sides `send_copy` or both loaning ahead.
fn bench_iceoryx2_floor(c: &mut Criterion, name: &str, loan_ahead: bool) -> serde_json::Value {
    let prefix = unique("floor");
    let mut t = IceoryxFloor::open(&prefix, loan_ahead);
    let kind = if loan_ahead {
        "iceoryx2_loan"
    } else {
        "iceoryx2"
    };
    iceoryx2_ping_pong(c, name, kind, &prefix, &mut t)
}

fn iceoryx2_ping_pong(
    c: &mut Criterion,
    name: &str,
    peer_kind: &str,
    prefix: &str,
    t: &mut impl Transport,
) -> serde_json::Value {
    let mut peer = Peer::rust(peer_kind, prefix);
    let mut cmd = command();
    connect(t, &mut peer, &mut cmd);
    let p = measure(c, name, t, &mut cmd);
    quit(t);
    peer.stop(false, Duration::from_secs(2));
    p
}

fn bench_iceoryx2_python(c: &mut Criterion) -> Option<serde_json::Value> {
    let root = repo_root();
    let python = root.join(".venv/bin/python");
    if !python.exists() {
        eprintln!(
            "ipc bench: {} missing (run `make venv`): skipping Rust <-> Python",
            python.display()
        );
        return None;
    }
    let prefix = unique("py");
    let mut t = Iceoryx2::new(ControllerPorts::open(&prefix).expect("the controller's ports open"));
    let dir = results_dir();
    std::fs::create_dir_all(&dir).expect("bench-results directory");
    let log_path = dir.join("python_echo.log");
    let log = std::fs::File::create(&log_path).expect("python echo log");
    let mut cmd = Command::new(&python);
    cmd.args([
        "-m",
        "sim_host",
        "--config",
        "configs/sim/flat.toml",
        "--echo",
    ])
    .arg("--service-prefix")
    .arg(&prefix)
    .current_dir(&root)
    .stdout(log.try_clone().expect("log handle"))
    .stderr(log);
    let mut peer = Peer::spawn(cmd, "Python sim host --echo");
    let mut c_cmd = command();
    connect(&mut t, &mut peer, &mut c_cmd);
    let p = measure(c, "iceoryx2_rust_python", &mut t, &mut c_cmd);
    peer.stop(true, Duration::from_secs(5));
    Some(p)
}

fn bench_uds(c: &mut Criterion) -> serde_json::Value {
    let dir = std::env::temp_dir().join(unique("uds"));
    std::fs::create_dir_all(&dir).expect("socket directory");
    let ours = dir.join("bench.sock");
    let socket = UnixDatagram::bind(&ours).expect("bind the benchmark's socket");
    let mut peer = Peer::rust("uds", ours.to_str().expect("utf-8 temp path"));
    socket
        .set_read_timeout(Some(CONNECT_TIMEOUT))
        .expect("timeout");
    let mut hello = [0u8; 64];
    let (_, from) = socket
        .recv_from(&mut hello)
        .expect("the UDS peer says hello");
    let path = from.as_pathname().expect("the peer's socket has a path");
    socket.connect(path).expect("connect to the peer");
    socket.set_nonblocking(true).expect("non-blocking");
    let mut t = Datagram {
        socket,
        buf: [0; 1024],
    };
    let mut cmd = command();
    connect(&mut t, &mut peer, &mut cmd);
    let p = measure(c, "uds_rust_rust", &mut t, &mut cmd);
    quit(&mut t);
    peer.stop(false, Duration::from_secs(2));
    let _ = std::fs::remove_dir_all(&dir);
    p
}

fn bench_udp(c: &mut Criterion) -> serde_json::Value {
    let socket = UdpSocket::bind("127.0.0.1:0").expect("bind a loopback UDP socket");
    let ours = socket.local_addr().expect("local address").to_string();
    let mut peer = Peer::rust("udp", &ours);
    socket
        .set_read_timeout(Some(CONNECT_TIMEOUT))
        .expect("timeout");
    let mut hello = [0u8; 64];
    let (_, from) = socket
        .recv_from(&mut hello)
        .expect("the UDP peer says hello");
    socket.connect(from).expect("connect to the peer");
    socket.set_nonblocking(true).expect("non-blocking");
    let mut t = Datagram {
        socket,
        buf: [0; 1024],
    };
    let mut cmd = command();
    connect(&mut t, &mut peer, &mut cmd);
    let p = measure(c, "udp_rust_rust", &mut t, &mut cmd);
    quit(&mut t);
    peer.stop(false, Duration::from_secs(2));
    p
}

/// The core-to-core floor: two threads on the two cores bounce one cache line.
fn bench_core_to_core(c: &mut Criterion, pinned: bool) -> serde_json::Value {
    #[repr(align(128))]
    struct Line(AtomicU64);
    let line = Arc::new(Line(AtomicU64::new(0)));
    let other = Arc::clone(&line);
    let peer = std::thread::spawn(move || {
        if pinned {
            pin_to(PEER_CPU);
        }
        let mut seen = 0u64;
        let mut spins = 0u32;
        let mut last_activity = Instant::now();
        loop {
            let v = other.0.load(Ordering::Acquire);
            if v == QUIT {
                return;
            }
            if v % 2 == 1 {
                other.0.store(v + 1, Ordering::Release);
                continue;
            }
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(1 << 14) {
                if v != seen {
                    seen = v;
                    last_activity = Instant::now();
                } else if last_activity.elapsed() > PEER_IDLE_EXIT {
                    return;
                }
            }
            std::hint::spin_loop();
        }
    });
    struct Ping<'a>(&'a AtomicU64);
    impl Ping<'_> {
        #[inline]
        fn round_trip(&self) {
            let v = self.0.load(Ordering::Relaxed) + 1;
            self.0.store(v, Ordering::Release);
            let t0 = Instant::now();
            let mut spins = 0u32;
            while self.0.load(Ordering::Acquire) != v + 1 {
                spins = spins.wrapping_add(1);
                if spins.is_multiple_of(1 << 14) {
                    assert!(
                        t0.elapsed() < REPLY_TIMEOUT,
                        "the core-to-core peer is gone"
                    );
                }
                std::hint::spin_loop();
            }
        }
    }
    let ping = Ping(&line.0);
    let mut g = c.benchmark_group("ipc_round_trip");
    g.warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    g.bench_function("core_to_core_atomic", |b| {
        b.iter_custom(|iters| {
            let t0 = Instant::now();
            for _ in 0..iters {
                ping.round_trip();
            }
            t0.elapsed()
        })
    });
    g.finish();
    let mut v: Vec<u64> = Vec::with_capacity(TAIL_SAMPLES);
    let start = Instant::now();
    while v.len() < TAIL_SAMPLES && start.elapsed() < TAIL_TIME {
        let t0 = Instant::now();
        ping.round_trip();
        v.push(t0.elapsed().as_nanos() as u64);
    }
    v.sort_unstable();
    line.0.store(QUIT, Ordering::Release);
    let _ = peer.join();
    percentiles(&v)
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .unwrap_or_default()
        .trim()
        .to_string()
}

fn bench(c: &mut Criterion) {
    let load_before = loadavg();
    let pinned = two_cores() && pin_to(BENCH_CPU);
    PINNED.store(pinned, Ordering::Relaxed);
    if !pinned {
        eprintln!("ipc bench: fewer than two cores or pinning refused: running unpinned");
    }
    // A filtered run updates its entries of the last run's file and keeps the others.
    let dir = results_dir();
    let path = dir.join("ipc_round_trip.json");
    let mut results = std::fs::read_to_string(&path)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v.get("round_trip").and_then(|r| r.as_object().cloned()))
        .unwrap_or_default();
    for (name, peer) in [
        ("iceoryx2_rust_rust", "iceoryx2"),
        ("iceoryx2_rust_rust_loan_echo", "iceoryx2_loan"),
    ] {
        if selected(name) {
            results.insert(name.into(), bench_iceoryx2_rust(c, name, peer));
        }
    }
    for (name, loan_ahead) in [
        ("iceoryx2_floor_send_copy", false),
        ("iceoryx2_floor_loan", true),
    ] {
        if selected(name) {
            results.insert(name.into(), bench_iceoryx2_floor(c, name, loan_ahead));
        }
    }
    if selected("iceoryx2_rust_python") {
        if let Some(p) = bench_iceoryx2_python(c) {
            results.insert("iceoryx2_rust_python".into(), p);
        }
    }
    if selected("uds_rust_rust") {
        results.insert("uds_rust_rust".into(), bench_uds(c));
    }
    if selected("udp_rust_rust") {
        results.insert("udp_rust_rust".into(), bench_udp(c));
    }
    if selected("core_to_core_atomic") {
        results.insert("core_to_core_atomic".into(), bench_core_to_core(c, pinned));
    }
    let doc = serde_json::json!({
        "what": "round trip CommandSample out, SensorSample back; busy-poll ping-pong",
        "command_bytes": size_of::<CommandSample>(),
        "sensor_bytes": size_of::<SensorSample>(),
        "pinned": pinned.then_some([BENCH_CPU, PEER_CPU]),
        "round_trip": results,
        "loadavg_before": load_before,
        "loadavg_after": loadavg(),
    });
    std::fs::create_dir_all(&dir).expect("bench-results directory");
    let text = serde_json::to_string_pretty(&doc).expect("serialises");
    std::fs::write(&path, text + "\n").expect("write the tail figures");
    println!("ipc bench: tail figures in {}", path.display());
}

// ---------------------------------------------------------------------------------------------
// The echo peers (this executable, started with PEER_ENV set).

trait Echo {
    /// The sequence number of the next command, if one is waiting (read in place where the
    /// transport can, else copied into `scratch`).
    fn try_recv(&mut self, scratch: &mut CommandSample) -> Option<u64>;
    fn send(&mut self, reply: &SensorSample);
}

/// The iceoryx2 echo: commands read in place; replies copied in (`send_copy`) or loaned
/// before the wait.
struct IceoryxEcho {
    sub: IoxSubscriber<CommandSample>,
    sender: Sender<SensorSample>,
}

impl Echo for IceoryxEcho {
    #[inline]
    fn try_recv(&mut self, _scratch: &mut CommandSample) -> Option<u64> {
        self.sub.receive().ok().flatten().map(|s| s.seq)
    }
    #[inline]
    fn send(&mut self, reply: &SensorSample) {
        let _ = self.sender.send(reply);
    }
}

impl<S: DatagramSocket> Echo for Datagram<S> {
    #[inline]
    fn try_recv(&mut self, scratch: &mut CommandSample) -> Option<u64> {
        self.recv_into(scratch).then_some(scratch.seq)
    }
    #[inline]
    fn send(&mut self, reply: &SensorSample) {
        self.send_from(reply);
    }
}

/// Answers each command with a sensor sample of its sequence number until told to quit or idle
/// for too long.
fn echo(e: &mut impl Echo) {
    let mut cmd = CommandSample::zeroed();
    let mut reply = SensorSample::zeroed();
    reply.schema_version = SCHEMA_VERSION;
    let mut answered = 0u64;
    let mut seen = 0u64;
    let mut spins = 0u32;
    let mut last_activity = Instant::now();
    loop {
        if let Some(seq) = e.try_recv(&mut cmd) {
            if seq == QUIT {
                return;
            }
            reply.seq = seq;
            reply.applied_cmd_seq = seq;
            e.send(&reply);
            answered += 1;
            continue;
        }
        spins = spins.wrapping_add(1);
        // The clock is read only now and then, never on the answering path.
        if spins.is_multiple_of(1 << 12) {
            let now = Instant::now();
            if answered != seen {
                seen = answered;
                last_activity = now;
            }
            let idle = now - last_activity;
            if idle > PEER_IDLE_EXIT {
                return;
            }
            if idle > PEER_NAP_AFTER {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        std::hint::spin_loop();
    }
}

fn peer_main(kind: &str, arg: &str) {
    match kind {
        "iceoryx2" | "iceoryx2_loan" => {
            let names = ServiceNames::new(arg).expect("a valid prefix");
            let (node, _) = create_node("dmpwalk-bench-echo").expect("node");
            let command =
                open_stream::<CommandSample>(&node, &names.command(), CommandSample::TYPE_NAME)
                    .expect("command service");
            let sensor =
                open_stream::<SensorSample>(&node, &names.sensor(), SensorSample::TYPE_NAME)
                    .expect("sensor service");
            let mut e = IceoryxEcho {
                sub: command.subscriber_builder().create().expect("subscriber"),
                sender: Sender::new(
                    sensor.publisher_builder().create().expect("publisher"),
                    kind == "iceoryx2_loan",
                ),
            };
            echo(&mut e);
        }
        "uds" => {
            let dir = Path::new(arg).parent().expect("socket directory");
            let ours = dir.join("peer.sock");
            let socket = UnixDatagram::bind(&ours).expect("bind the peer's socket");
            socket.connect(arg).expect("connect to the benchmark");
            socket.send(b"hello").expect("hello");
            socket.set_nonblocking(true).expect("non-blocking");
            echo(&mut Datagram {
                socket,
                buf: [0; 1024],
            });
            let _ = std::fs::remove_file(&ours);
        }
        "udp" => {
            let socket = UdpSocket::bind("127.0.0.1:0").expect("bind");
            socket.connect(arg).expect("connect to the benchmark");
            socket.send(b"hello").expect("hello");
            socket.set_nonblocking(true).expect("non-blocking");
            echo(&mut Datagram {
                socket,
                buf: [0; 1024],
            });
        }
        other => panic!("unknown peer kind {other:?}"),
    }
}
