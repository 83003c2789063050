//! The limits form: the controller's published limits ([`LiveState`]) pre-filled, every typed
//! value checked at once by the supervisor's own validation ([`Limits::with_toml`]), so a bad
//! value (a torque limit over the 80 N m hard maximum, an empty angle range) is refused with the
//! key and the reason. What is sent is only the form's keys: the controller applies them over its
//! current limits (the others, the subject's ROM included, stay) and refuses while a protocol
//! runs.

use super::field_edit::{CheckedForm, FieldEditor};
use crate::refusal::Refusal;
use ipc::LiveState;
use safety::{Limits, LimitsError};

/// Longest value the operator may type, bytes.
const MAX_VALUE_LEN: usize = 24;

/// Which TOML table a key is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Table {
    Top,
    AxisA,
    AxisB,
}

/// One limit on the form.
#[derive(Debug, Clone, PartialEq)]
pub struct LimitField {
    /// The dotted key, as the supervisor names it in a refusal.
    pub key: &'static str,
    /// What it is, for the operator.
    pub label: &'static str,
    /// Its unit.
    pub unit: &'static str,
    /// The value as typed or loaded (empty: not known, not sent).
    pub value: String,
    table: Table,
    integer: bool,
}

impl LimitField {
    fn leaf(&self) -> &'static str {
        self.key.rsplit('.').next().unwrap_or(self.key)
    }
}

/// The limits form.
#[derive(Debug, Clone)]
pub struct LimitsForm {
    fields: Vec<LimitField>,
    selected: usize,
    editor: FieldEditor,
}

impl Default for LimitsForm {
    fn default() -> Self {
        Self::new()
    }
}

fn field(
    key: &'static str,
    label: &'static str,
    unit: &'static str,
    table: Table,
    integer: bool,
) -> LimitField {
    LimitField {
        key,
        label,
        unit,
        value: String::new(),
        table,
        integer,
    }
}

/// `v` as a TOML float (`80.0`, `0.9`), empty when not finite.
fn float_text(v: f64) -> String {
    if v.is_finite() {
        format!("{v:?}")
    } else {
        String::new()
    }
}

impl LimitsForm {
    /// The form with nothing loaded yet.
    pub fn new() -> Self {
        Self {
            fields: vec![
                field(
                    "axis_a.torque_limit_nm",
                    "torque limit A",
                    "N m",
                    Table::AxisA,
                    false,
                ),
                field(
                    "axis_b.torque_limit_nm",
                    "torque limit B",
                    "N m",
                    Table::AxisB,
                    false,
                ),
                field(
                    "warning_fraction",
                    "warning band",
                    "of limit",
                    Table::Top,
                    false,
                ),
                field(
                    "axis_a.max_velocity_deg_s",
                    "max velocity A",
                    "deg/s",
                    Table::AxisA,
                    false,
                ),
                field(
                    "axis_a.angle_min_deg",
                    "angle A min",
                    "deg",
                    Table::AxisA,
                    false,
                ),
                field(
                    "axis_a.angle_max_deg",
                    "angle A max",
                    "deg",
                    Table::AxisA,
                    false,
                ),
                field(
                    "operator_watchdog_cycles",
                    "UI watchdog",
                    "cycles",
                    Table::Top,
                    true,
                ),
            ],
            selected: 0,
            editor: FieldEditor::new(MAX_VALUE_LEN),
        }
    }

    /// Fill the fields with the limits the controller publishes.
    pub fn load(&mut self, s: &LiveState) {
        let values = [
            float_text(s.limit_torque_a_nm),
            float_text(s.limit_torque_b_nm),
            float_text(s.warning_fraction),
            float_text(s.max_velocity_a_deg_s),
            float_text(s.angle_min_a_deg),
            float_text(s.angle_max_a_deg),
            if s.operator_watchdog_cycles > 0 {
                s.operator_watchdog_cycles.to_string()
            } else {
                String::new()
            },
        ];
        for (f, v) in self.fields.iter_mut().zip(values) {
            f.value = v;
        }
        self.editor.reset();
    }

    /// The fields.
    pub fn fields(&self) -> &[LimitField] {
        &self.fields
    }

    /// The selected field.
    pub fn selected(&self) -> usize {
        self.selected
    }

    /// The form as TOML, with `value` in place of the field `at` (if given).
    fn toml_with(&self, at: Option<(usize, &str)>) -> Result<String, Refusal> {
        let mut tables = [String::new(), String::new(), String::new()];
        for (i, f) in self.fields.iter().enumerate() {
            let raw = match at {
                Some((j, v)) if j == i => v,
                _ => f.value.as_str(),
            }
            .trim();
            if raw.is_empty() {
                continue;
            }
            let value = if f.integer {
                raw.parse::<u32>()
                    .map(|n| n.to_string())
                    .map_err(|_| Refusal::NotAWholeNumber {
                        label: f.label.into(),
                        text: raw.into(),
                    })?
            } else {
                raw.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .map(|v| format!("{v:?}"))
                    .ok_or_else(|| Refusal::NotANumber {
                        label: f.label.into(),
                        text: raw.into(),
                    })?
            };
            let t = match f.table {
                Table::Top => 0,
                Table::AxisA => 1,
                Table::AxisB => 2,
            };
            tables[t].push_str(&format!("{} = {value}\n", f.leaf()));
        }
        let mut out = tables[0].clone();
        for (name, body) in [("axis_a", &tables[1]), ("axis_b", &tables[2])] {
            if !body.is_empty() {
                out.push_str(&format!("[{name}]\n{body}"));
            }
        }
        Ok(out)
    }

    /// The TOML the controller is sent (only the form's keys).
    pub fn body_toml(&self) -> String {
        self.toml_with(None).unwrap_or_default()
    }

    /// Whether every field is filled and the whole is valid (`Err`: why not).
    pub fn check_all(&self) -> Result<(), Refusal> {
        if let Some(f) = self.fields.iter().find(|f| f.value.trim().is_empty()) {
            return Err(Refusal::NotKnown {
                label: f.label.into(),
            });
        }
        let text = self.toml_with(None)?;
        self.judge(&text)
    }

    fn check(&self, at: usize, value: &str) -> Result<(), Refusal> {
        let text = self.toml_with(Some((at, value)))?;
        self.judge(&text)
    }

    /// The limits' own check of `text`, a refusal naming the field as the screen shows it.
    fn judge(&self, text: &str) -> Result<(), Refusal> {
        match Limits::default().with_toml(text) {
            Ok(_) => Ok(()),
            Err(LimitsError::Invalid { key, value, reason }) => {
                let label = self
                    .fields
                    .iter()
                    .find(|f| f.key == key)
                    .map_or(key, |f| f.label);
                Err(Refusal::OutOfBounds {
                    label: label.into(),
                    value: value.to_string(),
                    reason: reason.into(),
                })
            }
            Err(e) => Err(Refusal::Limits(e)),
        }
    }

    /// Select the next (`delta` > 0) or previous field.
    pub fn move_selection(&mut self, delta: isize) {
        let n = self.fields.len() as isize;
        if n > 0 {
            self.selected = (self.selected as isize + delta).rem_euclid(n) as usize;
        }
    }
}

impl CheckedForm for LimitsForm {
    fn editor(&self) -> &FieldEditor {
        &self.editor
    }

    fn editor_mut(&mut self) -> &mut FieldEditor {
        &mut self.editor
    }

    fn selected_key(&self) -> Option<String> {
        self.fields.get(self.selected).map(|f| f.key.to_string())
    }

    fn selected_value(&self) -> Option<String> {
        self.fields.get(self.selected).map(|f| f.value.clone())
    }

    fn check_selected(&self, text: &str) -> Result<(), Refusal> {
        self.check(self.selected, text)
    }

    fn take_selected(&mut self, text: &str) {
        if let Some(f) = self.fields.get_mut(self.selected) {
            f.value = text.trim().to_string();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn loaded() -> LimitsForm {
        let mut f = LimitsForm::new();
        let s = LiveState {
            limit_torque_a_nm: 80.0,
            limit_torque_b_nm: 40.0,
            warning_fraction: 0.9,
            max_velocity_a_deg_s: 20.0,
            angle_min_a_deg: -120.0,
            angle_max_a_deg: 0.0,
            operator_watchdog_cycles: 50,
            ..LiveState::default()
        };
        f.load(&s);
        f
    }

    #[test]
    fn loads_the_published_limits_and_sends_them_as_toml() {
        let f = loaded();
        f.check_all().unwrap();
        let body = f.body_toml();
        assert_eq!(
            body,
            "warning_fraction = 0.9\noperator_watchdog_cycles = 50\n[axis_a]\n\
             torque_limit_nm = 80.0\nmax_velocity_deg_s = 20.0\nangle_min_deg = -120.0\n\
             angle_max_deg = 0.0\n[axis_b]\ntorque_limit_nm = 40.0\n"
        );
        let l = Limits::from_toml(&body).unwrap();
        assert_eq!(l.axis_a.torque_limit_nm, 80.0);
        assert_eq!(l.operator_watchdog_cycles, 50);
    }

    #[test]
    fn a_torque_limit_over_the_hard_maximum_is_refused_as_typed() {
        let mut f = loaded();
        f.begin_edit_with('9');
        f.type_char('0');
        let why = f.edit().unwrap().refusal.clone().unwrap().to_string();
        assert!(why.starts_with("torque limit A = 90: "), "{why}");
        assert!(!f.commit());
        assert_eq!(f.last_refusal().unwrap().0, "axis_a.torque_limit_nm");
        f.backspace();
        f.backspace();
        f.type_char('6');
        f.type_char('0');
        assert!(f.commit());
        assert_eq!(f.fields()[0].value, "60");
        assert!(f.body_toml().contains("torque_limit_nm = 60.0\n"));
        // Whole numbers only for the watchdog; not a number at all is said so.
        f.move_selection(-1);
        f.begin_edit_with('1');
        f.type_char('.');
        f.type_char('5');
        assert!(matches!(
            f.edit().unwrap().refusal,
            Some(Refusal::NotAWholeNumber { .. })
        ));
        f.cancel_edit();
        assert!(f.check_all().is_ok());
    }

    #[test]
    fn an_unloaded_form_cannot_be_sent() {
        let f = LimitsForm::new();
        assert!(f.check_all().unwrap_err().to_string().contains("not known"));
    }
}
