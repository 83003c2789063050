//! `tbm doctor`'s judgement of the host, sans-IO: what the machine's PC needs for the 50 Hz loop
//! and the CAN bus (README, "The machine's PC"), judged from facts the command gathers at the edge
//! (files under `/proc` and `/sys`, resource limits, a probe thread, `ip -details -json link`).

use std::fmt;

pub use crate::rt::LOOP_PRIORITY;

/// A transmit queue shorter than this many frames is worth lengthening: the kernel's default of
/// 10 is filled by one cycle's SYNC and RPDOs together with a start-up's SDO requests.
pub const MIN_TX_QUEUE_LEN: u32 = 100;

/// Share of the time lost in scheduling gaps of 100 us or more above which the host is too
/// noisy for the loop's wake-up aim (p99 < 1 ms needs far under 1 %).
pub const MAX_GAP_SHARE: f64 = 0.01;

/// What the command found on the host.
#[derive(Debug, Clone, Default)]
pub struct HostFacts {
    /// `uname -r`.
    pub kernel_release: String,
    /// `uname -v` (a PREEMPT_RT kernel says so there).
    pub kernel_version: String,
    /// `/sys/kernel/realtime` reads 1 (PREEMPT_RT kernels), if the file exists.
    pub realtime_flag: Option<bool>,
    /// `/proc/cmdline`.
    pub cmdline: String,
    /// `/sys/devices/system/cpu/isolated` (empty: none).
    pub isolated_cpus: String,
    /// A probe thread was granted SCHED_FIFO at [`LOOP_PRIORITY`].
    pub fifo_granted: bool,
    /// The probe could lock its memory (`mlockall`).
    pub memory_locked: bool,
    /// RLIMIT_RTPRIO (soft; `None`: unlimited).
    pub rtprio_limit: Option<u64>,
    /// RLIMIT_MEMLOCK in bytes (soft; `None`: unlimited).
    pub memlock_limit: Option<u64>,
    /// Running as root (limits do not apply).
    pub root: bool,
    /// Why a raw CAN socket could not be opened (`None`: it opens, the kernel has SocketCAN).
    pub socketcan_error: Option<String>,
    /// The CAN interfaces of the host.
    pub can_interfaces: Vec<CanInterface>,
    /// The interface the bus URL names (`--bus socketcan:IF`), if one.
    pub wanted_interface: Option<String>,
    /// The bitrate the machine's bus runs at (`--bitrate`), if given.
    pub wanted_bitrate: Option<u32>,
    /// `scaling_governor` of each CPU that has one.
    pub governors: Vec<String>,
    /// The machine's own scheduling gaps (a short `tbm bench machine`), if measured.
    pub gaps: Option<Gaps>,
}

/// One CAN network interface.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CanInterface {
    /// `can0`, `vcan0`, ...
    pub name: String,
    /// A virtual interface (vcan): for tests, not the machine.
    pub virtual_can: bool,
    /// Administratively up.
    pub up: bool,
    /// The configured bitrate, bit/s.
    pub bitrate: Option<u32>,
    /// The CAN controller's state (`ERROR-ACTIVE`, `ERROR-PASSIVE`, `BUS-OFF`, ...).
    pub state: Option<String>,
    /// `txqueuelen`, frames.
    pub tx_queue_len: Option<u32>,
}

/// What a short spin on the monotonic clock measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gaps {
    /// How long it spun, s.
    pub spun_s: f64,
    /// Share of that time lost in gaps of 100 us or more.
    pub share_over_100us: f64,
    /// The longest gap, ms.
    pub longest_ms: f64,
}

/// What is checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Check {
    /// A PREEMPT_RT kernel.
    Kernel,
    /// CPUs kept free of other work for the loop.
    CpuIsolation,
    /// SCHED_FIFO for the loop's thread.
    RealtimePriority,
    /// Locked memory for the loop (no page faults in a cycle).
    MemoryLock,
    /// SocketCAN in the kernel.
    SocketCan,
    /// The machine's CAN interface: present, up, bitrate, controller state, queue.
    CanInterface,
    /// CPU frequency scaling.
    CpuGovernor,
    /// The host's own scheduling gaps.
    SchedulingGaps,
}

impl Check {
    /// Every check, in the order reported.
    pub const ALL: [Check; 8] = [
        Check::Kernel,
        Check::CpuIsolation,
        Check::RealtimePriority,
        Check::MemoryLock,
        Check::SocketCan,
        Check::CanInterface,
        Check::CpuGovernor,
        Check::SchedulingGaps,
    ];

    /// Its name in the report.
    pub fn name(self) -> &'static str {
        match self {
            Check::Kernel => "kernel",
            Check::CpuIsolation => "CPU isolation",
            Check::RealtimePriority => "SCHED_FIFO",
            Check::MemoryLock => "memory lock",
            Check::SocketCan => "SocketCAN",
            Check::CanInterface => "CAN interface",
            Check::CpuGovernor => "CPU governor",
            Check::SchedulingGaps => "scheduling gaps",
        }
    }
}

/// How a check came out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Verdict {
    /// As the machine needs it.
    Ok,
    /// Works, but worth changing.
    Advice,
    /// The machine cannot run safely in real time without it.
    Missing,
}

impl fmt::Display for Verdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(match self {
            Verdict::Ok => "ok",
            Verdict::Advice => "advice",
            Verdict::Missing => "MISSING",
        })
    }
}

/// One line of the report.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    /// What was checked.
    pub check: Check,
    /// How it came out.
    pub verdict: Verdict,
    /// What was found.
    pub said: String,
    /// What to do (none when all is well).
    pub fix: Option<String>,
}

impl Finding {
    fn new(check: Check, verdict: Verdict, said: String, fix: Option<&str>) -> Self {
        Self {
            check,
            verdict,
            said,
            fix: fix.map(str::to_string),
        }
    }
}

/// Judge the host: one finding per [`Check`], in [`Check::ALL`]'s order.
pub fn examine(f: &HostFacts) -> Vec<Finding> {
    Check::ALL.iter().map(|&c| judge(c, f)).collect()
}

fn limit(v: Option<u64>) -> String {
    v.map_or_else(|| "unlimited".into(), |n| n.to_string())
}

fn judge(check: Check, f: &HostFacts) -> Finding {
    use Verdict::*;
    match check {
        Check::Kernel => {
            let rt = f.realtime_flag == Some(true) || f.kernel_version.contains("PREEMPT_RT");
            if rt {
                Finding::new(
                    check,
                    Ok,
                    format!("{} (PREEMPT_RT)", f.kernel_release),
                    None,
                )
            } else {
                Finding::new(
                    check,
                    Missing,
                    format!("{} is not a PREEMPT_RT kernel", f.kernel_release),
                    Some(
                        "install and boot a PREEMPT_RT kernel (Debian: linux-image-rt-amd64); a \
                         standard kernel's wake-ups can be milliseconds late",
                    ),
                )
            }
        }
        Check::CpuIsolation => {
            let isolated = !f.isolated_cpus.trim().is_empty()
                || f.cmdline
                    .split_whitespace()
                    .any(|w| w.starts_with("isolcpus="));
            if isolated {
                Finding::new(
                    check,
                    Ok,
                    format!("isolated CPUs: {}", f.isolated_cpus.trim()),
                    None,
                )
            } else {
                Finding::new(
                    check,
                    Advice,
                    "no CPU is isolated".into(),
                    Some(
                        "add isolcpus=N nohz_full=N rcu_nocbs=N to the kernel command line and run \
                         tbm with taskset -c N",
                    ),
                )
            }
        }
        Check::RealtimePriority => {
            if f.fifo_granted {
                Finding::new(
                    check,
                    Ok,
                    format!("granted at priority {LOOP_PRIORITY}"),
                    None,
                )
            } else {
                Finding::new(
                    check,
                    Missing,
                    format!(
                        "not granted at priority {LOOP_PRIORITY} (RLIMIT_RTPRIO {})",
                        limit(f.rtprio_limit)
                    ),
                    Some(
                        "let the operator's group use it: '@tbm - rtprio 90' in \
                         /etc/security/limits.d/tbm.conf, then log in again",
                    ),
                )
            }
        }
        Check::MemoryLock => {
            if f.memory_locked {
                Finding::new(check, Ok, "mlockall granted".into(), None)
            } else {
                Finding::new(
                    check,
                    Missing,
                    format!(
                        "mlockall refused (RLIMIT_MEMLOCK {} bytes)",
                        limit(f.memlock_limit)
                    ),
                    Some("'@tbm - memlock unlimited' in /etc/security/limits.d/tbm.conf"),
                )
            }
        }
        Check::SocketCan => match &f.socketcan_error {
            None => Finding::new(check, Ok, "a raw CAN socket opens".into(), None),
            Some(why) => Finding::new(
                check,
                Missing,
                format!("no raw CAN socket: {why}"),
                Some("load the modules (modprobe can can_raw can_dev) or use a kernel with CAN"),
            ),
        },
        Check::CanInterface => judge_interface(f),
        Check::CpuGovernor => {
            let slow: Vec<&String> = f.governors.iter().filter(|g| *g != "performance").collect();
            if f.governors.is_empty() {
                Finding::new(check, Ok, "no frequency scaling here".into(), None)
            } else if slow.is_empty() {
                Finding::new(check, Ok, "performance on every CPU".into(), None)
            } else {
                Finding::new(
                    check,
                    Advice,
                    format!(
                        "{} of {} CPUs scale their frequency ({})",
                        slow.len(),
                        f.governors.len(),
                        slow[0]
                    ),
                    Some(
                        "cpupower frequency-set -g performance (a slow clock ramps up late in a cycle)",
                    ),
                )
            }
        }
        Check::SchedulingGaps => match f.gaps {
            None => Finding::new(
                check,
                Advice,
                "not measured".into(),
                Some("tbm bench machine"),
            ),
            Some(g) if g.share_over_100us <= MAX_GAP_SHARE => Finding::new(
                check,
                Ok,
                format!(
                    "{:.2} % of {:.1} s lost in gaps of 100 us or more, longest {:.2} ms",
                    100.0 * g.share_over_100us,
                    g.spun_s,
                    g.longest_ms
                ),
                None,
            ),
            Some(g) => Finding::new(
                check,
                Advice,
                format!(
                    "{:.2} % of {:.1} s lost in gaps of 100 us or more (at most {:.0} %), longest {:.2} ms",
                    100.0 * g.share_over_100us,
                    g.spun_s,
                    100.0 * MAX_GAP_SHARE,
                    g.longest_ms
                ),
                Some(
                    "find what interrupts the CPU (a virtual machine's host, SMIs, other tasks): \
                     tbm bench machine --seconds 10",
                ),
            ),
        },
    }
}

fn judge_interface(f: &HostFacts) -> Finding {
    use Verdict::*;
    let check = Check::CanInterface;
    let iface = match &f.wanted_interface {
        Some(name) => match f.can_interfaces.iter().find(|i| &i.name == name) {
            Some(i) => i,
            None => {
                return Finding::new(
                    check,
                    Missing,
                    format!("{name} does not exist"),
                    Some(
                        "plug the CAN adapter in, or name the one there is with --bus socketcan:IF",
                    ),
                );
            }
        },
        None => match f.can_interfaces.iter().find(|i| !i.virtual_can) {
            Some(i) => i,
            None => {
                let virtual_only: Vec<&str> =
                    f.can_interfaces.iter().map(|i| i.name.as_str()).collect();
                return Finding::new(
                    check,
                    Missing,
                    if virtual_only.is_empty() {
                        "no CAN interface".into()
                    } else {
                        format!("only virtual ones ({}), for tests", virtual_only.join(", "))
                    },
                    Some(
                        "plug the USB or PCI CAN adapter in; then ip link set can0 up type can \
                         bitrate BITRATE and ip link set can0 txqueuelen 1000",
                    ),
                );
            }
        },
    };
    let name = &iface.name;
    let mut problems: Vec<String> = Vec::new();
    let mut advice: Vec<String> = Vec::new();
    if !iface.up {
        problems.push("it is down".into());
    }
    if !iface.virtual_can {
        match (iface.bitrate, f.wanted_bitrate) {
            (None, _) => problems.push("no bitrate set".into()),
            (Some(b), Some(w)) if b != w => {
                problems.push(format!("bitrate {b}, the machine's bus runs at {w}"));
            }
            _ => {}
        }
    }
    if let Some(s) = &iface.state
        && s != "ERROR-ACTIVE"
    {
        problems.push(format!("its controller is {s}"));
    }
    if let Some(q) = iface.tx_queue_len
        && q < MIN_TX_QUEUE_LEN
    {
        advice.push(format!("txqueuelen {q} (at least {MIN_TX_QUEUE_LEN})"));
    }
    let kind = if iface.virtual_can {
        "virtual (vcan)"
    } else {
        "hardware"
    };
    let bitrate = iface
        .bitrate
        .map_or_else(String::new, |b| format!(", {b} bit/s"));
    let queue = iface
        .tx_queue_len
        .map_or_else(String::new, |q| format!(", txqueuelen {q}"));
    let about = format!("{name}: {kind}{bitrate}{queue}");
    if !problems.is_empty() {
        Finding::new(
            check,
            Missing,
            format!("{about}: {}", problems.join(", ")),
            Some(&format!(
                "ip link set {name} down; ip link set {name} type can bitrate BITRATE \
                 restart-ms 100; ip link set {name} up"
            )),
        )
    } else if !advice.is_empty() {
        Finding::new(
            check,
            Advice,
            format!("{about}: {}", advice.join(", ")),
            Some(&format!("ip link set {name} txqueuelen 1000")),
        )
    } else {
        Finding::new(check, Ok, about, None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ready_host() -> HostFacts {
        HostFacts {
            kernel_release: "6.1.0-27-rt-amd64".into(),
            kernel_version: "#1 SMP PREEMPT_RT Debian 6.1.115-1".into(),
            realtime_flag: Some(true),
            cmdline: "BOOT_IMAGE=/vmlinuz ro isolcpus=1 nohz_full=1".into(),
            isolated_cpus: "1\n".into(),
            fifo_granted: true,
            memory_locked: true,
            rtprio_limit: Some(95),
            memlock_limit: None,
            root: false,
            socketcan_error: None,
            can_interfaces: vec![CanInterface {
                name: "can0".into(),
                virtual_can: false,
                up: true,
                bitrate: Some(1_000_000),
                state: Some("ERROR-ACTIVE".into()),
                tx_queue_len: Some(1000),
            }],
            wanted_interface: None,
            wanted_bitrate: Some(1_000_000),
            governors: vec!["performance".into(); 2],
            gaps: Some(Gaps {
                spun_s: 1.0,
                share_over_100us: 0.0001,
                longest_ms: 0.05,
            }),
        }
    }

    #[test]
    fn a_host_set_up_as_the_readme_says_passes_every_check() {
        let findings = examine(&ready_host());
        assert_eq!(findings.len(), Check::ALL.len());
        for f in &findings {
            assert_eq!(f.verdict, Verdict::Ok, "{f:?}");
            assert!(f.fix.is_none());
        }
    }

    fn verdict(f: &HostFacts, check: Check) -> Finding {
        examine(f).into_iter().find(|x| x.check == check).unwrap()
    }

    /// This development machine: a standard kernel in a VM, no SocketCAN, no limits granted.
    #[test]
    fn a_development_vm_is_told_what_it_lacks() {
        let f = HostFacts {
            kernel_release: "6.1.0-27-amd64".into(),
            kernel_version: "#1 SMP PREEMPT_DYNAMIC Debian".into(),
            realtime_flag: None,
            socketcan_error: Some("Address family not supported by protocol".into()),
            can_interfaces: Vec::new(),
            governors: Vec::new(),
            gaps: Some(Gaps {
                spun_s: 1.0,
                share_over_100us: 0.09,
                longest_ms: 12.0,
            }),
            ..HostFacts::default()
        };
        let k = verdict(&f, Check::Kernel);
        assert_eq!(k.verdict, Verdict::Missing);
        assert!(k.said.contains("not a PREEMPT_RT kernel"), "{k:?}");
        assert_eq!(verdict(&f, Check::SocketCan).verdict, Verdict::Missing);
        assert_eq!(
            verdict(&f, Check::RealtimePriority).verdict,
            Verdict::Missing
        );
        assert!(
            verdict(&f, Check::RealtimePriority)
                .said
                .contains("unlimited")
        );
        assert_eq!(verdict(&f, Check::MemoryLock).verdict, Verdict::Missing);
        let i = verdict(&f, Check::CanInterface);
        assert_eq!(
            (i.verdict, i.said.as_str()),
            (Verdict::Missing, "no CAN interface")
        );
        assert_eq!(verdict(&f, Check::CpuIsolation).verdict, Verdict::Advice);
        assert_eq!(verdict(&f, Check::SchedulingGaps).verdict, Verdict::Advice);
        assert_eq!(verdict(&f, Check::CpuGovernor).verdict, Verdict::Ok);
        // Every problem says what to do.
        for x in examine(&f) {
            assert_eq!(x.fix.is_some(), x.verdict != Verdict::Ok, "{x:?}");
        }
    }

    #[test]
    fn the_can_interface_is_judged_on_state_bitrate_and_queue() {
        let mut f = ready_host();
        let i = &mut f.can_interfaces[0];
        i.up = false;
        i.bitrate = Some(500_000);
        i.state = Some("BUS-OFF".into());
        let x = verdict(&f, Check::CanInterface);
        assert_eq!(x.verdict, Verdict::Missing);
        assert_eq!(
            x.said,
            "can0: hardware, 500000 bit/s, txqueuelen 1000: it is down, bitrate 500000, the \
             machine's bus runs at 1000000, its controller is BUS-OFF"
        );
        let mut f = ready_host();
        f.can_interfaces[0].tx_queue_len = Some(10);
        let x = verdict(&f, Check::CanInterface);
        assert_eq!(x.verdict, Verdict::Advice, "{x:?}");
        assert!(x.fix.unwrap().contains("txqueuelen 1000"));
        let mut f = ready_host();
        f.can_interfaces[0].bitrate = None;
        assert!(
            verdict(&f, Check::CanInterface)
                .said
                .contains("no bitrate set")
        );
    }

    #[test]
    fn only_vcan_is_not_the_machine_unless_named() {
        let mut f = ready_host();
        f.can_interfaces = vec![CanInterface {
            name: "vcan0".into(),
            virtual_can: true,
            up: true,
            tx_queue_len: Some(1000),
            ..CanInterface::default()
        }];
        let x = verdict(&f, Check::CanInterface);
        assert_eq!(x.verdict, Verdict::Missing);
        assert!(x.said.contains("only virtual ones (vcan0)"), "{x:?}");
        f.wanted_interface = Some("vcan0".into());
        let x = verdict(&f, Check::CanInterface);
        assert_eq!(x.verdict, Verdict::Ok, "{x:?}");
        f.wanted_interface = Some("can1".into());
        assert!(
            verdict(&f, Check::CanInterface)
                .said
                .contains("can1 does not exist")
        );
    }
}
