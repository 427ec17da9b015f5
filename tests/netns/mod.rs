//! Real links between the robot (this namespace) and a laptop in a network namespace the
//! test makes, removed on drop:
//!
//! - `Veth`: a veth pair, the link a cable or an access point gives; cut it with
//!   `ip link set ... down`.
//! - `Lossy`: two TUN devices joined by a forwarder thread of the test's own that delays
//!   every IP packet and drops a seeded fraction of them, both ways. The kernel here has
//!   no `netem` qdisc and no tc classifiers or actions (tried: `netem`, `prio`, `u32`,
//!   `matchall`, `gact` are unknown), so latency and loss are made in user space, on
//!   whole packets: TCP under it retransmits as it would over a lossy Wi-Fi link.

#![allow(dead_code)]

pub mod deployment;

use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::{AsRawFd, FromRawFd};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub fn ip(args: &[&str]) -> bool {
    Command::new("ip")
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// Names and addresses unique to this test process and `tag`.
struct Plan {
    ns: String,
    robot_if: String,
    laptop_if: String,
    robot_ip: String,
    laptop_ip: String,
}

impl Plan {
    fn new(tag: u32) -> Self {
        let id = (std::process::id() % 5_000) * 2 + tag;
        let subnet = 1 + (std::process::id() + tag) % 250;
        let third = 200 + tag;
        Self {
            ns: format!("cmar-lap-{id}"),
            robot_if: format!("cmr{id}"),
            laptop_if: format!("cml{id}"),
            robot_ip: format!("10.{third}.{subnet}.1"),
            laptop_ip: format!("10.{third}.{subnet}.2"),
        }
    }

    fn in_ns(&self, args: &[&str]) -> bool {
        let mut a = vec!["netns", "exec", &self.ns, "ip"];
        a.extend_from_slice(args);
        ip(&a)
    }

    /// Moves `laptop_if` into the namespace and gives both ends their addresses.
    fn address(&self) -> bool {
        ip(&["link", "set", &self.laptop_if, "netns", &self.ns])
            && ip(&[
                "addr",
                "add",
                &format!("{}/30", self.robot_ip),
                "dev",
                &self.robot_if,
            ])
            && ip(&["link", "set", &self.robot_if, "up"])
            && self.in_ns(&[
                "addr",
                "add",
                &format!("{}/30", self.laptop_ip),
                "dev",
                &self.laptop_if,
            ])
            && self.in_ns(&["link", "set", &self.laptop_if, "up"])
            && self.in_ns(&["link", "set", "lo", "up"])
    }

    fn remove(&self) {
        ip(&["link", "del", &self.robot_if]);
        ip(&["netns", "del", &self.ns]);
    }
}

/// The laptop's namespace behind a veth pair.
pub struct Veth {
    plan: Plan,
}

impl Veth {
    /// None without root or iproute2.
    pub fn make() -> Option<Self> {
        let plan = Plan::new(0);
        let ok = ip(&["netns", "add", &plan.ns])
            && ip(&[
                "link",
                "add",
                &plan.robot_if,
                "type",
                "veth",
                "peer",
                "name",
                &plan.laptop_if,
            ])
            && plan.address();
        let link = Self { plan };
        ok.then_some(link)
    }

    pub fn ns(&self) -> &str {
        &self.plan.ns
    }

    pub fn robot_ip(&self) -> &str {
        &self.plan.robot_ip
    }

    /// `tc` here, or with `in_ns` inside the laptop's namespace.
    fn tc(&self, in_ns: bool) -> Command {
        let mut c = Command::new(if in_ns { "ip" } else { "tc" });
        if in_ns {
            c.args(["netns", "exec", &self.plan.ns, "tc"]);
        }
        c.stderr(Stdio::null());
        c
    }

    /// Shapes both ends' egress to `kbit` kbit/s with a token bucket (`tc qdisc ... tbf`,
    /// 20 ms of burst, at most 100 ms queued): a narrow link, each way.
    pub fn shape(&self, kbit: u32) -> bool {
        let burst = format!("{}b", (kbit as usize * 1000 / 8 / 50).max(4096));
        let rate = format!("{kbit}kbit");
        [(false, &self.plan.robot_if), (true, &self.plan.laptop_if)]
            .into_iter()
            .all(|(in_ns, dev)| {
                self.tc(in_ns)
                    .args(["qdisc", "add", "dev", dev, "root", "tbf", "rate", &rate])
                    .args(["burst", &burst, "latency", "100ms"])
                    .stdout(Stdio::null())
                    .status()
                    .is_ok_and(|s| s.success())
            })
    }

    /// `(bytes sent, packets dropped)` by each end's shaper, the robot's end first.
    pub fn shaped(&self) -> [(u64, u64); 2] {
        [(false, &self.plan.robot_if), (true, &self.plan.laptop_if)].map(|(in_ns, dev)| {
            let out = self
                .tc(in_ns)
                .args(["-s", "qdisc", "show", "dev", dev])
                .output()
                .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
                .unwrap_or_default();
            // " Sent 123 bytes 4 pkt (dropped 5, overlimits 6 requeues 0)"
            let words: Vec<&str> = out.split_whitespace().collect();
            let after = |w: &str| {
                words
                    .iter()
                    .position(|x| *x == w)
                    .and_then(|i| words.get(i + 1))
                    .and_then(|v| v.trim_end_matches(',').parse().ok())
                    .unwrap_or(0)
            };
            (after("Sent"), after("(dropped"))
        })
    }

    /// Sets the laptop's end of the link down (a cut) or up again.
    pub fn set_laptop_side(&self, up: bool) -> bool {
        let state = if up { "up" } else { "down" };
        self.plan
            .in_ns(&["link", "set", &self.plan.laptop_if, state])
    }
}

impl Drop for Veth {
    fn drop(&mut self) {
        self.plan.remove();
    }
}

/// What a `Lossy` link did, each way counted together.
#[derive(Default)]
pub struct Counts {
    pub forwarded: AtomicU64,
    pub dropped: AtomicU64,
}

/// The laptop's namespace behind two TUN devices and a forwarder that delays each packet
/// by `one_way` and drops a `loss` fraction, seeded.
pub struct Lossy {
    plan: Plan,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    pub counts: Arc<Counts>,
}

const TUNSETIFF: libc::c_ulong = 0x4004_54ca;

#[repr(C)]
struct IfReq {
    name: [u8; libc::IFNAMSIZ],
    flags: libc::c_short,
    _pad: [u8; 22],
}

/// Opens the TUN device `name` (raw IP packets, no header).
fn tun(name: &str) -> Option<File> {
    // SAFETY: plain syscalls on a descriptor this function owns; `req` outlives the ioctl.
    unsafe {
        let fd = libc::open(c"/dev/net/tun".as_ptr(), libc::O_RDWR | libc::O_CLOEXEC);
        if fd < 0 {
            return None;
        }
        let file = File::from_raw_fd(fd);
        let mut req = IfReq {
            name: [0; libc::IFNAMSIZ],
            flags: (libc::IFF_TUN | libc::IFF_NO_PI) as libc::c_short,
            _pad: [0; 22],
        };
        req.name[..name.len()].copy_from_slice(name.as_bytes());
        (libc::ioctl(file.as_raw_fd(), TUNSETIFF, &mut req) >= 0).then_some(file)
    }
}

/// Waits up to 100 ms for `file` to be readable.
fn readable(file: &File) -> bool {
    let mut p = libc::pollfd {
        fd: file.as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: one pollfd, valid for the call.
    unsafe { libc::poll(&mut p, 1, 100) > 0 }
}

impl Lossy {
    /// None without root, iproute2 or /dev/net/tun.
    pub fn make(one_way: Duration, loss: f64, seed: u64) -> Option<Self> {
        let plan = Plan::new(1);
        if !ip(&["netns", "add", &plan.ns]) {
            return None;
        }
        let (Some(robot), Some(laptop)) = (tun(&plan.robot_if), tun(&plan.laptop_if)) else {
            plan.remove();
            return None;
        };
        if !plan.address() {
            plan.remove();
            return None;
        }
        let stop = Arc::new(AtomicBool::new(false));
        let counts = Arc::new(Counts::default());
        let robot_w = robot.try_clone().ok()?;
        let laptop_w = laptop.try_clone().ok()?;
        let mut threads = Vec::new();
        for (i, (from, to)) in [(robot, laptop_w), (laptop, robot_w)]
            .into_iter()
            .enumerate()
        {
            let (tx, rx) = channel::<(Instant, Vec<u8>)>();
            let (stop_r, counts_r) = (stop.clone(), counts.clone());
            let mut rng = ChaCha8Rng::seed_from_u64(seed + i as u64);
            let mut from = from;
            threads.push(std::thread::spawn(move || {
                let mut buf = vec![0u8; 65_536];
                while !stop_r.load(Ordering::Relaxed) {
                    if !readable(&from) {
                        continue;
                    }
                    let Ok(n) = from.read(&mut buf) else { break };
                    if rng.gen_bool(loss) {
                        counts_r.dropped.fetch_add(1, Ordering::Relaxed);
                        continue;
                    }
                    let _ = tx.send((Instant::now() + one_way, buf[..n].to_vec()));
                }
            }));
            let (stop_w, counts_w) = (stop.clone(), counts.clone());
            threads.push(std::thread::spawn(move || {
                deliver(rx, to, &stop_w, &counts_w)
            }));
        }
        Some(Self {
            plan,
            stop,
            threads,
            counts,
        })
    }

    pub fn ns(&self) -> &str {
        &self.plan.ns
    }

    pub fn robot_ip(&self) -> &str {
        &self.plan.robot_ip
    }
}

/// Writes each packet when its time comes; the delay is the same for all, so order holds.
fn deliver(rx: Receiver<(Instant, Vec<u8>)>, mut to: File, stop: &AtomicBool, counts: &Counts) {
    while !stop.load(Ordering::Relaxed) {
        let (at, packet) = match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(p) => p,
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        if let Some(wait) = at.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        // A packet the kernel refuses (the device going down) is lost, as on a wire.
        if to.write(&packet).is_ok() {
            counts.forwarded.fetch_add(1, Ordering::Relaxed);
        }
    }
}

impl Drop for Lossy {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
        self.plan.remove();
    }
}
