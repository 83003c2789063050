//! The emulated sensor and instrument nodes honour a producer heartbeat time (0x1017) written by
//! SDO: none before (boot-up only), then one heartbeat every period, the period changing with
//! the next write. Lock-step: periods are counted in 20 ms SYNC cycles.

mod common;

use common::Bench;

/// The plant's SYNC counts at which node `id` sent a heartbeat (not its boot-up) in `from..to`.
fn heartbeat_cycles(b: &Bench, id: u8, from: u64, to: u64) -> Vec<u64> {
    b.plant_frames
        .iter()
        .filter(|(c, f)| {
            (from..to).contains(c)
                && f.std_id() == Some(0x700 + u16::from(id))
                && f.payload() != [0x00]
        })
        .map(|(c, _)| *c)
        .collect()
}

fn gaps(cycles: &[u64]) -> Vec<u64> {
    cycles.windows(2).map(|w| w[1] - w[0]).collect()
}

#[test]
fn sensor_and_instrument_produce_heartbeats_at_the_written_period() {
    let mut b = Bench::new();
    for id in [3u8, 10] {
        b.cycles(20);
        let before = b.cycle;
        assert!(
            heartbeat_cycles(&b, id, 0, before + 1).is_empty(),
            "node {id}: a heartbeat before 0x1017 was written"
        );
        b.write(id, 0x1017, 0, &100u16.to_le_bytes()).unwrap();
        assert_eq!(b.read(id, 0x1017, 0).unwrap(), 100u16.to_le_bytes());
        let from = b.cycle;
        b.cycles(100);
        let hb = heartbeat_cycles(&b, id, from, b.cycle);
        // 100 ms = 5 cycles of 20 ms: 100 cycles hold 20 heartbeats, evenly spaced.
        assert!((19..=21).contains(&hb.len()), "node {id}: {hb:?}");
        assert!(gaps(&hb).iter().all(|g| *g == 5), "node {id}: {hb:?}");
        // Pre-operational until started: the heartbeat says so (0x7F).
        let last = b
            .plant_frames
            .iter()
            .rev()
            .find(|(_, f)| f.std_id() == Some(0x700 + u16::from(id)));
        assert_eq!(last.unwrap().1.payload(), [0x7F]);

        b.write(id, 0x1017, 0, &200u16.to_le_bytes()).unwrap();
        let from = b.cycle;
        b.cycles(100);
        let hb = heartbeat_cycles(&b, id, from, b.cycle);
        assert!((9..=11).contains(&hb.len()), "node {id}: {hb:?}");
        assert!(gaps(&hb).iter().all(|g| *g == 10), "node {id}: {hb:?}");

        b.write(id, 0x1017, 0, &0u16.to_le_bytes()).unwrap();
        let from = b.cycle + 1;
        b.cycles(50);
        assert!(
            heartbeat_cycles(&b, id, from, b.cycle + 1).is_empty(),
            "node {id}: 0 stops the heartbeat"
        );
    }
}
