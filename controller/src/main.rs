//! `tbm`: the operator's program for the trunk-bending machine.

fn main() {
    println!("tbm: not yet");
}
