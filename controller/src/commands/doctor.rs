//! `tbm doctor`: gather the host's facts (files under `/proc` and `/sys`, resource limits, a probe
//! thread, `ip -details -json link`, a short spin on the clock) and print
//! [`controller::doctor::examine`]'s judgement. Exit status 1 when anything the machine needs is
//! missing.

use std::path::Path;
use std::time::Duration;

use controller::doctor::{self, CanInterface, Gaps, HostFacts, LOOP_PRIORITY, Verdict};
use controller::rt::spawn_rt;

use super::bench_machine;

/// `tbm doctor`'s options.
#[derive(Debug, clap::Args)]
pub struct DoctorArgs {
    /// The machine's bus (`socketcan:can0`): its interface is the one judged (default: the first
    /// hardware CAN interface).
    #[arg(long, value_name = "URL")]
    bus: Option<String>,
    /// The bitrate the machine's bus runs at, bit/s (default: whatever is set is reported).
    #[arg(long, value_name = "BPS")]
    bitrate: Option<u32>,
    /// Seconds to spin on the clock for the scheduling gaps (0: skip).
    #[arg(long, default_value_t = 1.0, value_name = "S")]
    gap_seconds: f64,
}

/// Examine this host and print what it lacks.
pub fn run(args: &DoctorArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.gap_seconds.is_finite() && (0.0..=60.0).contains(&args.gap_seconds),
        "--gap-seconds must be in [0, 60]"
    );
    let wanted_interface = match &args.bus {
        None => None,
        Some(url) => Some(
            url.strip_prefix("socketcan:")
                .map(str::to_string)
                .ok_or_else(|| {
                    anyhow::anyhow!(
                        "--bus {url}: tbm doctor checks a SocketCAN interface (socketcan:IF)"
                    )
                })?,
        ),
    };
    let facts = gather(wanted_interface, args.bitrate, args.gap_seconds)?;
    let findings = doctor::examine(&facts);
    println!(
        "tbm doctor: this host ({}) for the machine",
        facts.kernel_release
    );
    for f in &findings {
        println!("  [{:>7}] {:<16} {}", f.verdict, f.check.name(), f.said);
        if let Some(fix) = &f.fix {
            println!("            {:<16} fix: {fix}", "");
        }
    }
    let missing = findings
        .iter()
        .filter(|f| f.verdict == Verdict::Missing)
        .count();
    anyhow::ensure!(
        missing == 0,
        "{missing} of {} checks MISSING: this host cannot run the machine in real time yet (README, \"The machine's PC\")",
        findings.len()
    );
    Ok(())
}

fn read(path: impl AsRef<Path>) -> Option<String> {
    std::fs::read_to_string(path).ok()
}

fn gather(
    wanted_interface: Option<String>,
    wanted_bitrate: Option<u32>,
    gap_seconds: f64,
) -> anyhow::Result<HostFacts> {
    let (kernel_release, kernel_version) = uname();
    let probe = spawn_rt("tbm-doctor", true, LOOP_PRIORITY, |setup| setup)?
        .join()
        .map_err(|_| anyhow::anyhow!("the probe thread panicked"))?;
    // The probe's mlockall must not pin the rest of this short run (the spin allocates nothing).
    // SAFETY: munlockall has no memory-safety preconditions.
    unsafe { libc::munlockall() };
    let gaps = if gap_seconds > 0.0 {
        let s = bench_machine::spin(
            Duration::from_secs_f64(gap_seconds),
            probe.fifo_priority.is_some(),
        )?;
        Some(Gaps {
            spun_s: s.elapsed.as_secs_f64(),
            share_over_100us: s.share_over_100us(),
            longest_ms: s.max_gap.as_secs_f64() * 1e3,
        })
    } else {
        None
    };
    Ok(HostFacts {
        kernel_release,
        kernel_version,
        realtime_flag: read("/sys/kernel/realtime").map(|s| s.trim() == "1"),
        cmdline: read("/proc/cmdline").unwrap_or_default(),
        isolated_cpus: read("/sys/devices/system/cpu/isolated").unwrap_or_default(),
        fifo_granted: probe.fifo_priority.is_some(),
        memory_locked: probe.memory_locked,
        rtprio_limit: rlimit(libc::RLIMIT_RTPRIO),
        memlock_limit: rlimit(libc::RLIMIT_MEMLOCK),
        // SAFETY: geteuid has no preconditions.
        root: unsafe { libc::geteuid() } == 0,
        socketcan_error: socketcan_probe(),
        can_interfaces: can_interfaces(),
        wanted_interface,
        wanted_bitrate,
        governors: governors(),
        gaps,
    })
}

/// `uname -r` and `uname -v`.
fn uname() -> (String, String) {
    // SAFETY: uname fills the zeroed struct; its fields are NUL-terminated C strings.
    unsafe {
        let mut u: libc::utsname = std::mem::zeroed();
        if libc::uname(&mut u) != 0 {
            return ("unknown kernel".into(), String::new());
        }
        let s = |f: &[libc::c_char]| {
            std::ffi::CStr::from_ptr(f.as_ptr())
                .to_string_lossy()
                .into_owned()
        };
        (s(&u.release), s(&u.version))
    }
}

/// A soft resource limit (`None`: unlimited).
fn rlimit(resource: libc::__rlimit_resource_t) -> Option<u64> {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes the struct it is given.
    if unsafe { libc::getrlimit(resource, &mut r) } != 0 || r.rlim_cur == libc::RLIM_INFINITY {
        return None;
    }
    Some(r.rlim_cur)
}

/// Why a raw CAN socket does not open (`None`: it does, the kernel has SocketCAN).
fn socketcan_probe() -> Option<String> {
    // SAFETY: socket and close on a descriptor this function owns.
    unsafe {
        let fd = libc::socket(libc::PF_CAN, libc::SOCK_RAW, libc::CAN_RAW);
        if fd < 0 {
            return Some(std::io::Error::last_os_error().to_string());
        }
        libc::close(fd);
    }
    None
}

/// ARPHRD_CAN: the link type of every CAN interface in `/sys/class/net/*/type`.
const ARPHRD_CAN: &str = "280";

/// The host's CAN interfaces, from sysfs and (bitrate, controller state, kind) `ip`.
fn can_interfaces() -> Vec<CanInterface> {
    let Ok(dir) = std::fs::read_dir("/sys/class/net") else {
        return Vec::new();
    };
    let mut out: Vec<CanInterface> = dir
        .filter_map(Result::ok)
        .filter(|e| read(e.path().join("type")).is_some_and(|t| t.trim() == ARPHRD_CAN))
        .map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let flags = read(e.path().join("flags"))
                .and_then(|f| u32::from_str_radix(f.trim().trim_start_matches("0x"), 16).ok())
                .unwrap_or(0);
            let mut i = CanInterface {
                up: flags & libc::IFF_UP as u32 != 0,
                tx_queue_len: read(e.path().join("tx_queue_len"))
                    .and_then(|q| q.trim().parse().ok()),
                // A hardware adapter has a device behind it; vcan has none.
                virtual_can: !e.path().join("device").exists(),
                name,
                ..CanInterface::default()
            };
            ip_details(&mut i);
            i
        })
        .collect();
    out.sort_by(|a, b| a.name.cmp(&b.name));
    out
}

/// Fill in what `ip -details -json link show dev IF` says (kind, bitrate, controller state).
fn ip_details(i: &mut CanInterface) {
    let Ok(out) = std::process::Command::new("ip")
        .args(["-details", "-json", "link", "show", "dev", &i.name])
        .output()
    else {
        return;
    };
    let Ok(v) = serde_json::from_slice::<serde_json::Value>(&out.stdout) else {
        return;
    };
    let info = &v[0]["linkinfo"];
    if let Some(kind) = info["info_kind"].as_str() {
        i.virtual_can = kind == "vcan" || kind == "vxcan";
    }
    let data = &info["info_data"];
    i.bitrate = data["bittiming"]["bitrate"]
        .as_u64()
        .and_then(|b| u32::try_from(b).ok());
    i.state = data["state"].as_str().map(str::to_string);
}

/// `scaling_governor` of every CPU that has frequency scaling.
fn governors() -> Vec<String> {
    let Ok(dir) = std::fs::read_dir("/sys/devices/system/cpu") else {
        return Vec::new();
    };
    let mut out: Vec<(String, String)> = dir
        .filter_map(Result::ok)
        .filter(|e| {
            let n = e.file_name();
            let n = n.to_string_lossy();
            n.strip_prefix("cpu")
                .is_some_and(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
        })
        .filter_map(|e| {
            let g = read(e.path().join("cpufreq/scaling_governor"))?;
            Some((
                e.file_name().to_string_lossy().into_owned(),
                g.trim().to_string(),
            ))
        })
        .collect();
    out.sort();
    out.into_iter().map(|(_, g)| g).collect()
}
