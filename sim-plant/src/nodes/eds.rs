//! CiA 306 electronic data sheets (EDS 4.0) of the emulated nodes, rendered from the very tables
//! their SDO servers use, so that standard CANopen tools can be pointed at them. The files under
//! `sim-plant/eds/` are these renderings (a test keeps them equal; `tbm-sim eds NODE` rewrites).

use firmware_bridge::busmap::NodeRole;
use firmware_bridge::canopen::ObjectAddress;
use std::fmt::Write as _;

use super::node::{Application, CanopenNode};
use super::od::{Access, DataType, Value};

/// Creation date written into every file (kept fixed so that renderings are reproducible).
const CREATION_DATE: &str = "12-12-2026";

fn section_of(index: u16) -> usize {
    match index {
        0x1000 | 0x1001 | 0x1018 => 0,
        0x2000..=0x5FFF => 2,
        _ => 1,
    }
}

fn default_value(v: &Value, dtype: DataType) -> String {
    match v {
        Value::Str(s) => s.clone(),
        Value::Int(i) if dtype.signed() => i.to_string(),
        Value::Int(i) if *i > 255 => format!("0x{i:X}"),
        Value::Int(i) => i.to_string(),
    }
}

/// The EDS text of `node`, named `file_name`, described by `description`.
pub fn render<A: Application>(node: &CanopenNode<A>, file_name: &str, description: &str) -> String {
    let entries = node.entries();
    let mut indices: Vec<u16> = entries.iter().map(|e| e.index).collect();
    indices.dedup();
    let mut s = String::new();
    let count = |dir: u16| {
        indices
            .iter()
            .filter(|i| (dir..dir + 4).contains(*i))
            .count()
    };
    let product = node.value(ObjectAddress::new(0x1018, 2)).int();
    let name = match node.value(ObjectAddress::new(0x1008, 0)) {
        Value::Str(s) => s,
        Value::Int(_) => String::new(),
    };
    let _ = write!(
        s,
        "[FileInfo]\r\nFileName={file_name}\r\nFileVersion=1\r\nFileRevision=0\r\nEDSVersion=4.0\r\n\
         Description={description}\r\nCreationTime=12:00PM\r\nCreationDate={CREATION_DATE}\r\n\
         CreatedBy=tbm-sim (sim-plant)\r\n\r\n\
         [DeviceInfo]\r\nVendorName=tbm project (simulated device)\r\nVendorNumber=0x00000000\r\n\
         ProductName={name}\r\nProductNumber=0x{product:08X}\r\nRevisionNumber=0x00010000\r\n\
         OrderCode=\r\nBaudRate_10=0\r\nBaudRate_20=0\r\nBaudRate_50=0\r\nBaudRate_125=1\r\n\
         BaudRate_250=1\r\nBaudRate_500=1\r\nBaudRate_800=0\r\nBaudRate_1000=1\r\n\
         SimpleBootUpMaster=0\r\nSimpleBootUpSlave=1\r\nGranularity=0\r\n\
         DynamicChannelsSupported=0\r\nGroupMessaging=0\r\nNrOfRXPDO={}\r\nNrOfTXPDO={}\r\n\
         LSS_Supported=0\r\n\r\n[DummyUsage]\r\nDummy0001=0\r\nDummy0002=0\r\nDummy0003=0\r\n\
         Dummy0004=0\r\nDummy0005=0\r\nDummy0006=0\r\nDummy0007=0\r\n\r\n",
        count(0x1400),
        count(0x1800),
    );
    for (k, title) in ["MandatoryObjects", "OptionalObjects", "ManufacturerObjects"]
        .iter()
        .enumerate()
    {
        let list: Vec<u16> = indices
            .iter()
            .copied()
            .filter(|i| section_of(*i) == k)
            .collect();
        let _ = write!(s, "[{title}]\r\nSupportedObjects={}\r\n", list.len());
        for (n, i) in list.iter().enumerate() {
            let _ = write!(s, "{}=0x{i:04X}\r\n", n + 1);
        }
        s.push_str("\r\n");
    }
    let var = |s: &mut String, head: &str, name: &str, e: &super::od::Entry| {
        let dv = default_value(&node.value(e.object()), e.dtype);
        let _ = write!(
            s,
            "[{head}]\r\nParameterName={name}\r\nObjectType=0x7\r\nDataType=0x{:04X}\r\n\
             AccessType={}\r\n",
            e.dtype.code(),
            e.access.eds()
        );
        if e.access != Access::Wo {
            let _ = write!(s, "DefaultValue={dv}\r\n");
        }
        let (lo, hi) = e.dtype.range();
        if e.access.writable() && (e.min, e.max) != (lo, hi) {
            let _ = write!(s, "LowLimit={}\r\nHighLimit={}\r\n", e.min, e.max);
        }
        let _ = write!(s, "PDOMapping={}\r\n\r\n", u8::from(e.pdo));
    };
    for index in indices {
        let subs: Vec<_> = entries.iter().filter(|e| e.index == index).collect();
        match subs.as_slice() {
            [e] if e.sub == 0 => var(&mut s, &format!("{index:04X}"), e.name, e),
            _ => {
                let name = subs.first().map_or("", |e| e.name);
                let n = subs.len();
                // RECORD (0x9) for the identity and PDO parameters, ARRAY (0x8) for the rest.
                let record = index == 0x1018 || (0x1400..=0x1BFF).contains(&index);
                let kind = if record { 0x9 } else { 0x8 };
                let _ = write!(
                    s,
                    "[{index:04X}]\r\nParameterName={name}\r\nObjectType=0x{kind:X}\r\nSubNumber={n}\r\n\r\n"
                );
                for e in subs {
                    let pname = if e.sub == 0 {
                        "Highest sub-index supported"
                    } else {
                        e.name
                    };
                    var(&mut s, &format!("{index:04X}sub{:X}", e.sub), pname, e);
                }
            }
        }
    }
    s
}

/// The EDS of the machine's node in the role `role`, as shipped in `sim-plant/eds/<name>.eds`;
/// `None` for the instrument of a machine built without it.
pub fn render_node(machine: &super::SimMachine, role: NodeRole) -> Option<String> {
    let file = format!("{}.eds", role.name());
    Some(match role {
        NodeRole::DriveA => render(
            machine.drive_a(),
            &file,
            "tbm-sim drive A (axis A), CiA 402",
        ),
        NodeRole::DriveB => render(
            machine.drive_b(),
            &file,
            "tbm-sim drive B (joint B), CiA 402",
        ),
        NodeRole::Sensor => render(machine.sensor(), &file, "tbm-sim sensor node, CiA 401/404"),
        NodeRole::Instrument => render(
            machine.instrument()?,
            &file,
            "tbm-sim virtual instrument (simulation only)",
        ),
    })
}
