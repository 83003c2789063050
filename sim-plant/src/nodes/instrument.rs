//! The simulation-only instrument node (node 10 in the bus map): the model's lumbar angle and
//! L4/5 loads (DESIGN.md, "Virtual plant"), sampled on SYNC into 0x2000:1..4.

use firmware_bridge::canopen::ObjectAddress;
use firmware_bridge::canopen::emcy::ErrorRegister;
use firmware_bridge::canopen::sdo::AbortCode;

use super::node::{Application, Ctx};
use super::od::{Access, DataType as T, Entry, Value};

/// What the instrument reports, in engineering units.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct InstrumentValues {
    /// Lumbar angle phi (L1 against L5), deg.
    pub lumbar_deg: f64,
    /// L4/5 disc compression, N.
    pub l45_compression_n: f64,
    /// L4/5 disc shear force, N (anterior shear positive).
    pub l45_shear_n: f64,
    /// Net L4/5 joint moment, N m.
    pub l45_moment_nm: f64,
}

/// The instrument's application.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct InstrumentApp {
    values: InstrumentValues,
    raw: [i16; 4],
}

impl InstrumentApp {
    /// An instrument reporting zeros until the first values.
    pub fn new() -> Self {
        Self::default()
    }

    /// The plant's values after a step.
    pub fn set_values(&mut self, values: InstrumentValues) {
        self.values = values;
    }
}

fn to_i16(v: f64, lsb: f64) -> i16 {
    (v / lsb).round().clamp(-32768.0, 32767.0) as i16
}

impl Application for InstrumentApp {
    fn device_type(&self) -> u32 {
        0
    }

    fn device_name(&self) -> &'static str {
        "tbm-sim virtual instrument (simulation only)"
    }

    fn product_code(&self) -> u32 {
        0x0000_0010
    }

    fn entries(&self) -> Vec<Entry> {
        vec![
            Entry::new(0x2000, 0, "Model outputs", T::U8, Access::Const),
            Entry::new(0x2000, 1, "Lumbar angle (0.01 deg)", T::I16, Access::Ro).mappable(),
            Entry::new(0x2000, 2, "L4/5 compression (N)", T::I16, Access::Ro).mappable(),
            Entry::new(0x2000, 3, "L4/5 shear (N)", T::I16, Access::Ro).mappable(),
            Entry::new(0x2000, 4, "L4/5 moment (0.01 N m)", T::I16, Access::Ro).mappable(),
        ]
    }

    fn read(&self, object: ObjectAddress) -> Option<Value> {
        let ObjectAddress { index, sub } = object;
        match (index, sub) {
            (0x2000, 0) => Some(Value::Int(4)),
            (0x2000, s @ 1..=4) => Some(Value::Int(self.raw[usize::from(s) - 1].into())),
            _ => None,
        }
    }

    fn write(&mut self, _: ObjectAddress, _: i64, _: &mut Ctx) -> Result<(), AbortCode> {
        Err(AbortCode::ReadOnly)
    }

    fn error_register(&self) -> ErrorRegister {
        ErrorRegister::empty()
    }

    fn on_sync(&mut self, _ctx: &mut Ctx) {
        let v = self.values;
        self.raw = [
            to_i16(v.lumbar_deg, 0.01),
            to_i16(v.l45_compression_n, 1.0),
            to_i16(v.l45_shear_n, 1.0),
            to_i16(v.l45_moment_nm, 0.01),
        ];
    }

    fn on_connection_lost(&mut self, _ctx: &mut Ctx) {}

    fn reset(&mut self) {
        self.raw = [0; 4];
    }
}
