//! candump -l lines and socketcand messages: no input panics.
#![no_main]

use firmware_bridge::{
    gateway::protocol::{MessageSplitter, parse_client},
    log::parse_line,
};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    for (i, line) in text.lines().enumerate() {
        let _ = parse_line(line, i + 1);
    }
    let mut s = MessageSplitter::default();
    s.push(data);
    while let Some(m) = s.next_message() {
        if let Ok(m) = m {
            let _ = parse_client(&m);
        }
    }
});
