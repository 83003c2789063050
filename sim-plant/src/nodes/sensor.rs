//! The emulated sensor node (node 3): the strain gauges on axis A and B and the angle sensors
//! phi_A, phi_B, phi_S as CiA 404 analog inputs (0x7130:1..5, 0.01 units per increment), the
//! e-stop as a CiA 401 input (0x6020:1), the sync pulse as a CiA 401 output (0x6220:1, RPDO),
//! and a status byte (0x2100). Measurement model in `sim-plant/MODEL.md`, "Sensor node".
//!
//! Each SYNC the node samples the true values the physics gave it, averaged over the period since
//! the last SYNC (an integrating converter: [`SensorApp::integrate`]): offset, drift and Gaussian
//! noise from a seeded PRNG, the ADC's resolution and saturation, then the bus resolution.

use firmware_bridge::canopen::ObjectAddress;
use firmware_bridge::canopen::emcy::ErrorRegister;
use firmware_bridge::canopen::sdo::AbortCode;

use super::node::{Application, Ctx};
use super::od::{Access, DataType as T, Entry, Value};
use super::prng::Rng;

/// Device type 0x1000: CiA 404 measuring device with analog and digital I/O.
pub const DEVICE_TYPE_SENSOR: u32 = 0x000F_0194;
/// Channels of 0x7130 in order.
pub const CHANNELS: [&str; 5] = ["torque_a", "torque_b", "angle_a", "angle_b", "angle_s"];
/// Bus resolution of 0x7130: 0.01 N m or deg per increment (bus map).
pub const BUS_LSB: f64 = 0.01;

/// The conversion window without a bus map's SYNC period, s (50 Hz).
pub const DEFAULT_WINDOW_S: f64 = 0.02;

/// Status byte 0x2100 bits 0..=4: the channel saturated (ADC at full scale).
pub const STATUS_SATURATED: u8 = 0x1F;
/// Status byte 0x2100 bit 6: the sync pulse output is high.
pub const STATUS_SYNC_OUT: u8 = 0x40;

/// One channel's measurement chain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelModel {
    /// Full scale of the ADC, +- this value (N m or deg).
    pub full_scale: f64,
    /// ADC bits over the full range.
    pub adc_bits: u32,
    /// Noise, rms (N m or deg).
    pub noise_rms: f64,
    /// Residual offset after tare (N m or deg).
    pub offset: f64,
}

impl ChannelModel {
    /// ADC resolution (one increment).
    pub fn adc_lsb(&self) -> f64 {
        2.0 * self.full_scale / f64::from(1u32 << self.adc_bits)
    }
}

/// The five channels' models (MODEL.md, "Sensor node").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorModel {
    /// In [`CHANNELS`] order.
    pub channels: [ChannelModel; 5],
}

impl Default for SensorModel {
    fn default() -> Self {
        // A 200 N m torque transducer (accuracy class 0.1: residual zero offset < 0.2 N m),
        // 16-bit ADC; a 16-bit absolute angle encoder (+-180 deg).
        let gauge = |offset| ChannelModel {
            full_scale: 200.0,
            adc_bits: 16,
            noise_rms: 0.05,
            offset,
        };
        let angle = ChannelModel {
            full_scale: 180.0,
            adc_bits: 16,
            noise_rms: 0.005,
            offset: 0.0,
        };
        Self {
            channels: [gauge(0.08), gauge(-0.05), angle, angle, angle],
        }
    }
}

/// Injected measurement faults of one channel.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChannelFault {
    /// Added offset (N m or deg).
    pub offset: f64,
    /// Drift per second since `drift_since_s` (N m/s or deg/s).
    pub drift_per_s: f64,
    /// When the drift started, s of `now`.
    pub drift_since_s: f64,
    /// Hold the last sample (a stuck ADC).
    pub frozen: bool,
}

/// The sensor node's application.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorApp {
    model: SensorModel,
    seed: u64,
    rng: Rng,
    truth: [f64; 5],
    window: Window,
    window_max_s: f64,
    raw: [i16; 5],
    saturated: u8,
    faults: [ChannelFault; 5],
    estop: bool,
    sync_out: bool,
}

impl SensorApp {
    /// A sensor node with `model`, its noise drawn from `seed`.
    pub fn new(model: SensorModel, seed: u64) -> Self {
        Self {
            model,
            seed,
            rng: Rng::new(seed),
            truth: [0.0; 5],
            window: Window::default(),
            window_max_s: DEFAULT_WINDOW_S,
            raw: [0; 5],
            saturated: 0,
            faults: [ChannelFault::default(); 5],
            estop: false,
            sync_out: false,
        }
    }

    /// The longest conversion, s: the SYNC period (default [`DEFAULT_WINDOW_S`]). While no SYNC
    /// comes (before the master starts, in NMT Stopped, a plant running on the wall clock) the
    /// converter keeps converting: a sample then is the mean of the last period, not of the gap.
    pub fn with_window_s(mut self, seconds: f64) -> Self {
        if seconds.is_finite() && seconds > 0.0 {
            self.window_max_s = seconds;
        }
        self
    }

    /// Set the true values (torque A, torque B in N m; angles A, B, S in deg) of the plant, held
    /// until the next sample: a step with no time over it (what [`integrate`](Self::integrate)
    /// collected so far is dropped).
    pub fn set_truth(&mut self, truth: [f64; 5]) {
        self.truth = truth;
        self.window = Window::default();
    }

    /// Add `span_s` seconds over which the true values had the time mean `mean` (in
    /// [`set_truth`](Self::set_truth)'s order) to the conversion under way. A sample is the mean
    /// over everything integrated since the last SYNC: the integrating (sinc1) converter of a
    /// strain-gauge amplifier whose output rate is the SYNC rate, and the encoders oversampled at
    /// the drive cycle and averaged in the node, so that all five channels share one window and
    /// one delay. Its first notch at the sample rate removes what is phase-locked to the SYNC
    /// (the drives' set-point steps), which an instantaneous sample would alias to a constant
    /// (MODEL.md, "Sensor node").
    pub fn integrate(&mut self, mean: [f64; 5], span_s: f64) {
        if !(span_s.is_finite() && span_s > 0.0) || mean.iter().any(|v| !v.is_finite()) {
            return;
        }
        // A conversion longer than the period starts again (1e-9: rounding of equal ticks).
        if self.window.span_s + span_s > self.window_max_s * (1.0 + 1e-9) {
            self.window = Window::default();
        }
        for (sum, v) in self.window.sum.iter_mut().zip(mean) {
            *sum += v * span_s;
        }
        self.window.span_s += span_s;
    }

    /// The last samples in bus increments.
    pub fn raw(&self) -> [i16; 5] {
        self.raw
    }

    /// The channel's injected faults.
    pub fn fault_mut(&mut self, channel: usize) -> Option<&mut ChannelFault> {
        self.faults.get_mut(channel)
    }

    /// Press (true) or release the e-stop.
    pub fn set_estop(&mut self, pressed: bool) {
        self.estop = pressed;
    }

    /// Whether the sync pulse output is high.
    pub fn sync_out(&self) -> bool {
        self.sync_out
    }

    fn sample(&mut self, now_s: f64) {
        if self.window.span_s > 0.0 {
            let span = self.window.span_s;
            self.truth = self.window.sum.map(|sum| sum / span);
            self.window = Window::default();
        }
        for k in 0..5 {
            let m = self.model.channels[k];
            let f = self.faults[k];
            // Draw the noise even when frozen, so a freeze does not shift the other channels.
            let noise = self.rng.gaussian() * m.noise_rms;
            if f.frozen {
                continue;
            }
            let drift = f.drift_per_s * (now_s - f.drift_since_s).max(0.0);
            let v = self.truth[k] + m.offset + f.offset + drift + noise;
            let lsb = m.adc_lsb();
            let top = m.full_scale - lsb;
            let adc = (v / lsb).round() * lsb;
            let sat = !(-m.full_scale..=top).contains(&adc);
            let adc = adc.clamp(-m.full_scale, top);
            if sat {
                self.saturated |= 1 << k;
            } else {
                self.saturated &= !(1 << k);
            }
            self.raw[k] = (adc / BUS_LSB).round().clamp(-32768.0, 32767.0) as i16;
        }
    }
}

impl Application for SensorApp {
    fn device_type(&self) -> u32 {
        DEVICE_TYPE_SENSOR
    }

    fn device_name(&self) -> &'static str {
        "tbm-sim sensor node"
    }

    fn product_code(&self) -> u32 {
        0x0000_0404
    }

    fn entries(&self) -> Vec<Entry> {
        use Access::{Ro, Rw};
        let mut e = vec![
            Entry::new(0x2100, 0, "Sensor status", T::U8, Ro).mappable(),
            Entry::new(0x6000, 0, "Read input 8-bit", T::U8, Ro),
            Entry::new(0x6000, 1, "Digital inputs 1-8", T::U8, Ro).mappable(),
            Entry::new(0x6020, 0, "Read input 1-bit", T::U8, Ro),
            Entry::new(0x6020, 1, "E-stop input", T::Bool, Ro).mappable(),
            Entry::new(0x6220, 0, "Write output 1-bit", T::U8, Ro),
            Entry::new(0x6220, 1, "Sync pulse output", T::Bool, Rw).mappable(),
            Entry::new(0x7130, 0, "AI input PV", T::U8, Ro),
        ];
        let names = [
            "Torque A (0.01 N m)",
            "Torque B (0.01 N m)",
            "Angle A (0.01 deg)",
            "Angle B (0.01 deg)",
            "Angle S (0.01 deg)",
        ];
        for (k, n) in names.into_iter().enumerate() {
            e.push(Entry::new(0x7130, k as u8 + 1, n, T::I16, Ro).mappable());
        }
        e
    }

    fn read(&self, object: ObjectAddress) -> Option<Value> {
        let ObjectAddress { index, sub } = object;
        let v: i64 = match (index, sub) {
            (0x2100, 0) => {
                (self.saturated | if self.sync_out { STATUS_SYNC_OUT } else { 0 }).into()
            }
            (0x6000, 0) | (0x6020, 0) | (0x6220, 0) => 1,
            (0x6000, 1) | (0x6020, 1) => self.estop.into(),
            (0x6220, 1) => self.sync_out.into(),
            (0x7130, 0) => 5,
            (0x7130, s @ 1..=5) => self.raw[usize::from(s) - 1].into(),
            _ => return None,
        };
        Some(Value::Int(v))
    }

    fn write(&mut self, object: ObjectAddress, v: i64, _ctx: &mut Ctx) -> Result<(), AbortCode> {
        let ObjectAddress { index, sub } = object;
        match (index, sub) {
            (0x6220, 1) => {
                let high = v != 0;
                if high != self.sync_out {
                    tracing::info!(high, "sensor: sync pulse output");
                }
                self.sync_out = high;
                Ok(())
            }
            _ => Err(AbortCode::ReadOnly),
        }
    }

    fn error_register(&self) -> ErrorRegister {
        ErrorRegister::empty()
    }

    fn on_sync(&mut self, ctx: &mut Ctx) {
        self.sample(ctx.now.as_secs_f64());
    }

    fn on_connection_lost(&mut self, _ctx: &mut Ctx) {}

    fn reset(&mut self) {
        let faults = self.faults;
        let estop = self.estop;
        let truth = self.truth;
        let window = self.window;
        let window_max_s = self.window_max_s;
        *self = Self::new(self.model, self.seed);
        self.window_max_s = window_max_s;
        // Faults and the e-stop are the world's, not the node's: they survive its reset.
        self.faults = faults;
        self.estop = estop;
        self.truth = truth;
        self.window = window;
    }
}

/// The conversion under way: the time integral of the true values since the last sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Window {
    sum: [f64; 5],
    span_s: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The noise and resolution MODEL.md states, measured on the bus values.
    #[test]
    fn noise_offset_and_resolution_as_modelled() {
        let mut s = SensorApp::new(SensorModel::default(), 7);
        s.set_truth([10.0, -20.0, -50.0, 104.0, 3.0]);
        let n = 5000;
        let mut sum = [0.0; 5];
        let mut sq = [0.0; 5];
        for k in 0..n {
            s.sample(k as f64 * 0.02);
            for (c, raw) in s.raw().iter().enumerate() {
                let v = f64::from(*raw) * BUS_LSB;
                sum[c] += v;
                sq[c] += v * v;
            }
        }
        let mean: Vec<f64> = sum.iter().map(|s| s / n as f64).collect();
        let sd: Vec<f64> = (0..5)
            .map(|c| (sq[c] / n as f64 - mean[c] * mean[c]).sqrt())
            .collect();
        assert!((mean[0] - 10.08).abs() < 0.01, "{mean:?}");
        assert!((mean[1] + 20.05).abs() < 0.01, "{mean:?}");
        assert!((sd[0] - 0.05).abs() < 0.005, "{sd:?}");
        // Angles: 0.005 deg noise under the 0.01 deg bus step.
        assert!((mean[3] - 104.0).abs() < 0.01);
        assert!(sd[3] < 0.01, "{sd:?}");
        // Saturation beyond the 200 N m full scale, flagged in 0x2100.
        s.set_truth([250.0, 0.0, 0.0, 0.0, 0.0]);
        s.sample(0.0);
        assert!(f64::from(s.raw()[0]) * BUS_LSB < 200.0);
        assert_eq!(s.read(ObjectAddress::new(0x2100, 0)), Some(Value::Int(1)));
    }

    /// A sample is the time mean of the period since the last one, whatever the pieces: a
    /// ripple locked to the SYNC (here a step at mid-period) gives its mean, not its last value.
    #[test]
    fn a_sample_is_the_mean_over_the_period() {
        let model = SensorModel {
            channels: [ChannelModel {
                noise_rms: 0.0,
                offset: 0.0,
                ..SensorModel::default().channels[0]
            }; 5],
        };
        let mut s = SensorApp::new(model, 1);
        s.integrate([10.0, 0.0, 1.0, 0.0, 0.0], 0.010);
        s.integrate([20.0, 0.0, 3.0, 0.0, 0.0], 0.005);
        s.integrate([40.0, 0.0, 5.0, 0.0, 0.0], 0.005);
        s.sample(0.02);
        let v = s.raw().map(|r| f64::from(r) * BUS_LSB);
        assert!((v[0] - 20.0).abs() < 0.01, "{v:?}");
        assert!((v[2] - 2.5).abs() < 0.01, "{v:?}");
        // No time since: the last mean is held.
        s.sample(0.02);
        assert!((f64::from(s.raw()[0]) * BUS_LSB - 20.0).abs() < 0.01);
        // Non-finite or empty pieces are not counted.
        s.integrate([f64::NAN; 5], 0.02);
        s.integrate([99.0; 5], 0.0);
        s.sample(0.04);
        assert!((f64::from(s.raw()[0]) * BUS_LSB - 20.0).abs() < 0.01);
        // A gap without SYNC: the sample is the last period's mean, not the gap's.
        for k in 0..50 {
            s.integrate([f64::from(k), 0.0, 0.0, 0.0, 0.0], 0.010);
        }
        s.sample(0.6);
        assert!(
            (f64::from(s.raw()[0]) * BUS_LSB - 48.5).abs() < 0.01,
            "{:?}",
            s.raw()
        );
    }
}
