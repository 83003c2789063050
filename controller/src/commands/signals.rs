//! Ctrl-C for headless runs: the first one stops the protocol safely (a trip: torque removed),
//! a second one ends the loop.

use std::sync::{
    Arc,
    atomic::{AtomicU32, Ordering},
};

static INTERRUPTS: AtomicU32 = AtomicU32::new(0);

extern "C" fn on_sigint(_: libc::c_int) {
    INTERRUPTS.fetch_add(1, Ordering::SeqCst);
}

/// Install the SIGINT/SIGTERM handler; the returned flag turns true at the first signal.
pub fn install_interrupt_flag() -> Arc<std::sync::atomic::AtomicBool> {
    let flag = Arc::new(std::sync::atomic::AtomicBool::new(false));
    // SAFETY: the handler only touches an atomic (async-signal-safe).
    unsafe {
        libc::signal(libc::SIGINT, on_sigint as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_sigint as *const () as libc::sighandler_t);
    }
    let f = flag.clone();
    std::thread::spawn(move || {
        loop {
            if INTERRUPTS.load(Ordering::SeqCst) > 0 {
                f.store(true, Ordering::SeqCst);
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    });
    flag
}

/// Whether a second interrupt came.
pub fn interrupted_twice() -> bool {
    INTERRUPTS.load(Ordering::SeqCst) >= 2
}
