//! The protocol form: one protocol chosen, its parameters pre-filled from the paper's defaults
//! ([`ProtocolSpec::all_defaults`]) and every typed value validated at once by
//! [`ProtocolSpec::from_toml`], so a bad value is refused with the protocol crate's own reason.
//!
//! A field holds a TOML value as written (`10.0`, `20`, `{ mode = "hold" }`); an empty field
//! removes the key (the protocol's default, or "absent" for optional keys).

use crate::refusal::Refusal;
use protocols::protocol::ProtocolSpec;
use safety::{BeyondLimits, DemandBounds};

use super::field_edit::{CheckedForm, FieldEditor};

/// Keys that a protocol's defaults leave out but the operator may set: (protocol, key, hint).
const OPTIONAL_KEYS: &[(&str, &str, &str)] = &[
    ("idle", "duration_s", "empty: until stopped"),
    (
        "static_hold",
        "angle_a_deg",
        "empty: hold the angle at the start",
    ),
];

/// Longest value the operator may type, bytes.
const MAX_VALUE_LEN: usize = 400;

/// One parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    /// The top-level TOML key.
    pub key: String,
    /// Its value as TOML text (empty: absent).
    pub value: String,
    /// A hint shown beside an optional key.
    pub hint: Option<&'static str>,
}

/// The protocol form. Each protocol keeps the values taken for it while another is chosen.
#[derive(Debug, Clone)]
pub struct ProtocolForm {
    /// Every protocol as last edited (the paper's defaults until a value is taken).
    choices: Vec<ProtocolSpec>,
    choice: usize,
    spec: ProtocolSpec,
    fields: Vec<Field>,
    selected: usize,
    editor: FieldEditor,
    /// The controller's limits the protocol's values must fit (`None`: not known yet).
    bounds: Option<DemandBounds>,
}

impl Default for ProtocolForm {
    fn default() -> Self {
        Self::new()
    }
}

impl ProtocolForm {
    /// The form on the cyclic flexion with the paper's defaults.
    pub fn new() -> Self {
        let choices = ProtocolSpec::all_defaults().to_vec();
        let choice = choices
            .iter()
            .position(|s| s.name() == "cyclic_flexion")
            .unwrap_or(0);
        let mut form = Self {
            spec: choices[choice].clone(),
            choices,
            choice,
            fields: Vec::new(),
            selected: 0,
            editor: FieldEditor::new(MAX_VALUE_LEN),
            bounds: None,
        };
        form.refill();
        form
    }

    /// The controller's limits, as its live state publishes them: typed values are checked
    /// against them too (`None`: not known yet, only the protocol's own bounds apply).
    pub fn set_bounds(&mut self, bounds: Option<DemandBounds>) {
        self.bounds = bounds;
    }

    /// The protocol's demands against the controller's limits (`Ok` while they are unknown).
    pub fn check_demands(&self) -> Result<(), BeyondLimits> {
        self.bounds
            .map_or(Ok(()), |b| safety::check_demands(&self.spec, &b))
    }

    /// Names of the protocols offered, in order.
    pub fn choice_names(&self) -> Vec<&'static str> {
        self.choices.iter().map(ProtocolSpec::name).collect()
    }

    /// Index of the chosen protocol.
    pub fn choice(&self) -> usize {
        self.choice
    }

    /// The protocol as it stands (always valid).
    pub fn spec(&self) -> &ProtocolSpec {
        &self.spec
    }

    /// The protocol as the TOML body of a start command.
    pub fn body_toml(&self) -> String {
        self.spec
            .to_toml()
            .unwrap_or_else(|_| format!("protocol = \"{}\"\n", self.spec.name()))
    }

    /// The parameters, in the protocol's order.
    pub fn fields(&self) -> &[Field] {
        &self.fields
    }

    /// Index of the selected field.
    pub fn selected(&self) -> usize {
        self.selected
    }

    /// Choose the protocol `delta` places on (wrapping), with the values last taken for it.
    pub fn cycle_protocol(&mut self, delta: isize) {
        if self.is_editing() || self.choices.is_empty() {
            return;
        }
        self.choices[self.choice] = self.spec.clone();
        let n = self.choices.len() as isize;
        self.choice = (self.choice as isize + delta).rem_euclid(n) as usize;
        self.spec = self.choices[self.choice].clone();
        self.selected = 0;
        self.editor.clear_refusal();
        self.refill();
    }

    /// Choose a protocol by name, with the values last taken for it; false if there is none of
    /// that name.
    pub fn choose(&mut self, name: &str) -> bool {
        match self.choices.iter().position(|s| s.name() == name) {
            Some(i) => {
                self.editor.reset();
                self.choices[self.choice] = self.spec.clone();
                self.choice = i;
                self.spec = self.choices[i].clone();
                self.selected = 0;
                self.refill();
                true
            }
            None => false,
        }
    }

    /// Back to the chosen protocol's defaults (the paper's).
    pub fn reset(&mut self) {
        self.editor.reset();
        let name = self.spec.name();
        if let Some(d) = ProtocolSpec::all_defaults()
            .into_iter()
            .find(|d| d.name() == name)
        {
            self.spec = d;
        }
        self.choices[self.choice] = self.spec.clone();
        self.refill();
    }

    /// Select the field `delta` places on (clamped).
    pub fn move_selection(&mut self, delta: isize) {
        if self.is_editing() || self.fields.is_empty() {
            return;
        }
        let last = self.fields.len() as isize - 1;
        self.selected = (self.selected as isize + delta).clamp(0, last) as usize;
    }

    /// The spec with `key` set to the TOML value `text` (empty: removed), or the reason why not.
    fn check(&self, key: &str, text: &str) -> Result<ProtocolSpec, Refusal> {
        let mut table: toml::Table =
            toml::from_str(&self.body_toml()).map_err(|e| Refusal::FormToml(e.to_string()))?;
        let text = text.trim();
        if text.is_empty() {
            table.remove(key);
        } else {
            let value: toml::Table = toml::from_str(&format!("v = {text}"))
                .map_err(|_| Refusal::NotAValue(text.to_string()))?;
            let Some(v) = value.get("v") else {
                return Err(Refusal::NotAValue(text.to_string()));
            };
            table.insert(key.to_string(), v.clone());
        }
        let text = toml::to_string(&table).map_err(|e| Refusal::FormToml(e.to_string()))?;
        let spec = ProtocolSpec::from_toml(&text).map_err(Refusal::Protocol)?;
        if let Some(b) = &self.bounds {
            safety::check_demands(&spec, b).map_err(Refusal::Demands)?;
        }
        Ok(spec)
    }

    /// Fields from the current spec, in the order its TOML writes them.
    fn refill(&mut self) {
        let body = self.body_toml();
        let table: toml::Table = toml::from_str(&body).unwrap_or_default();
        let mut fields = Vec::new();
        for line in body.lines() {
            let key = if let Some(rest) = line.strip_prefix('[') {
                rest.trim_end_matches(']').split('.').next().unwrap_or("")
            } else {
                line.split('=').next().unwrap_or("").trim()
            };
            if key.is_empty()
                || key == "protocol"
                || key.starts_with('#')
                || fields.iter().any(|f: &Field| f.key == key)
            {
                continue;
            }
            if let Some(v) = table.get(key) {
                fields.push(Field {
                    key: key.to_string(),
                    value: v.to_string(),
                    hint: None,
                });
            }
        }
        for (protocol, key, hint) in OPTIONAL_KEYS {
            if *protocol == self.spec.name() && !fields.iter().any(|f| f.key == *key) {
                fields.push(Field {
                    key: (*key).to_string(),
                    value: String::new(),
                    hint: Some(hint),
                });
            }
        }
        for f in &mut fields {
            if f.hint.is_none()
                && let Some((_, _, hint)) = OPTIONAL_KEYS
                    .iter()
                    .find(|(p, k, _)| *p == self.spec.name() && *k == f.key)
            {
                f.hint = Some(hint);
            }
        }
        self.fields = fields;
        self.selected = self.selected.min(self.fields.len().saturating_sub(1));
    }
}

impl CheckedForm for ProtocolForm {
    fn editor(&self) -> &FieldEditor {
        &self.editor
    }

    fn editor_mut(&mut self) -> &mut FieldEditor {
        &mut self.editor
    }

    fn selected_key(&self) -> Option<String> {
        self.fields.get(self.selected).map(|f| f.key.clone())
    }

    fn selected_value(&self) -> Option<String> {
        self.fields.get(self.selected).map(|f| f.value.clone())
    }

    fn check_selected(&self, text: &str) -> Result<(), Refusal> {
        let key = self.selected_key().ok_or(Refusal::NoField)?;
        self.check(&key, text).map(|_| ())
    }

    fn take_selected(&mut self, text: &str) {
        if let Some(spec) = self
            .selected_key()
            .and_then(|key| self.check(&key, text).ok())
        {
            self.spec = spec;
            self.refill();
        }
    }
}

/// An error message on one line: a TOML parse error's source excerpt (`2 | key = ..`, `|  ^^`)
/// and position line are dropped, its message lines joined.
pub fn one_line(s: &str) -> String {
    let mut out = String::new();
    for part in s.lines().map(str::trim) {
        let excerpt = part.starts_with('|')
            || part
                .split_once(" |")
                .is_some_and(|(n, _)| !n.is_empty() && n.chars().all(|c| c.is_ascii_digit()));
        if part.is_empty() || excerpt || part.contains("TOML parse error at") {
            continue;
        }
        if !out.is_empty() {
            out.push(' ');
        }
        out.push_str(part);
    }
    if out.is_empty() {
        s.trim().to_string()
    } else {
        out
    }
}
