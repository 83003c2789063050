//! Typing a value into a form's selected field, checked as it is typed: the line editing and
//! the Enter/refusal bookkeeping shared by the protocol form and the limits form. A form says
//! only how a value is checked and where an accepted value goes ([`CheckedForm`]).

use crate::refusal::Refusal;

/// The value being typed into the selected field.
#[derive(Debug, Clone, PartialEq)]
pub struct Edit {
    /// What has been typed.
    pub buffer: String,
    /// Why the typed value would be refused (`None`: valid).
    pub refusal: Option<Refusal>,
}

/// The editing state of one form: at most one value being typed, and the last refusal on Enter.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldEditor {
    max_len: usize,
    edit: Option<Edit>,
    last_refusal: Option<(String, Refusal)>,
}

impl FieldEditor {
    /// An editor taking values of at most `max_len` bytes.
    pub fn new(max_len: usize) -> Self {
        Self {
            max_len,
            edit: None,
            last_refusal: None,
        }
    }

    /// The value being typed, if any.
    pub fn edit(&self) -> Option<&Edit> {
        self.edit.as_ref()
    }

    /// The last value refused on Enter: (key, reason).
    pub fn last_refusal(&self) -> Option<(&str, &Refusal)> {
        self.last_refusal.as_ref().map(|(k, r)| (k.as_str(), r))
    }

    /// Stop typing and forget the last refusal (the form changed under it).
    pub fn reset(&mut self) {
        self.edit = None;
        self.last_refusal = None;
    }

    /// Forget the last refusal only.
    pub fn clear_refusal(&mut self) {
        self.last_refusal = None;
    }
}

/// A form whose selected field is edited through a [`FieldEditor`]. The provided methods are
/// the editing itself; every change of the typed text is checked at once.
pub trait CheckedForm {
    /// The form's editor.
    fn editor(&self) -> &FieldEditor;
    /// The form's editor, to change.
    fn editor_mut(&mut self) -> &mut FieldEditor;
    /// The key of the selected field, as a refusal names it (`None`: no field).
    fn selected_key(&self) -> Option<String>;
    /// The selected field's current value as text.
    fn selected_value(&self) -> Option<String>;
    /// Why `text` would be refused for the selected field (`Ok`: it would be taken).
    fn check_selected(&self, text: &str) -> Result<(), Refusal>;
    /// Take `text` (already checked) into the selected field.
    fn take_selected(&mut self, text: &str);

    /// The value being typed, if any.
    fn edit(&self) -> Option<&Edit> {
        self.editor().edit()
    }

    /// Whether a value is being typed.
    fn is_editing(&self) -> bool {
        self.editor().edit.is_some()
    }

    /// The last value refused on Enter: (key, reason).
    fn last_refusal(&self) -> Option<(&str, &Refusal)> {
        self.editor().last_refusal()
    }

    /// Start typing into the selected field, pre-filled with its value.
    fn begin_edit(&mut self) {
        if let Some(buffer) = self.selected_value() {
            let refusal = self.check_selected(&buffer).err();
            self.editor_mut().edit = Some(Edit { buffer, refusal });
        }
    }

    /// Start typing into the selected field with `c` as the first character (the old value
    /// replaced).
    fn begin_edit_with(&mut self, c: char) {
        if self.selected_key().is_some() {
            self.editor_mut().edit = Some(Edit {
                buffer: String::new(),
                refusal: None,
            });
            self.type_char(c);
        }
    }

    /// Type one character (control characters and characters past the length are ignored);
    /// the value is checked at once.
    fn type_char(&mut self, c: char) {
        if c.is_control() {
            return;
        }
        let editor = self.editor_mut();
        let max_len = editor.max_len;
        if let Some(e) = &mut editor.edit
            && e.buffer.len() + c.len_utf8() <= max_len
        {
            e.buffer.push(c);
        }
        self.revalidate();
    }

    /// Delete the last typed character.
    fn backspace(&mut self) {
        if let Some(e) = &mut self.editor_mut().edit {
            e.buffer.pop();
        }
        self.revalidate();
    }

    /// Take the typed value if valid (true); else keep typing and remember the refusal.
    fn commit(&mut self) -> bool {
        let Some(buffer) = self.edit().map(|e| e.buffer.clone()) else {
            return false;
        };
        let Some(key) = self.selected_key() else {
            self.editor_mut().edit = None;
            return false;
        };
        match self.check_selected(&buffer) {
            Ok(()) => {
                self.editor_mut().reset();
                self.take_selected(&buffer);
                true
            }
            Err(reason) => {
                let editor = self.editor_mut();
                editor.last_refusal = Some((key, reason.clone()));
                editor.edit = Some(Edit {
                    buffer,
                    refusal: Some(reason),
                });
                false
            }
        }
    }

    /// Drop the typed value, keep the field as it was.
    fn cancel_edit(&mut self) {
        self.editor_mut().edit = None;
    }

    /// Check the typed value again (after a change of it).
    fn revalidate(&mut self) {
        if let Some(buffer) = self.edit().map(|e| e.buffer.clone()) {
            let refusal = self.check_selected(&buffer).err();
            if let Some(e) = &mut self.editor_mut().edit {
                e.refusal = refusal;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One field holding a whole number under 100.
    struct Small {
        editor: FieldEditor,
        value: u32,
    }

    impl CheckedForm for Small {
        fn editor(&self) -> &FieldEditor {
            &self.editor
        }
        fn editor_mut(&mut self) -> &mut FieldEditor {
            &mut self.editor
        }
        fn selected_key(&self) -> Option<String> {
            Some("n".into())
        }
        fn selected_value(&self) -> Option<String> {
            Some(self.value.to_string())
        }
        fn check_selected(&self, text: &str) -> Result<(), Refusal> {
            match text.parse::<u32>() {
                Ok(n) if n < 100 => Ok(()),
                Ok(n) => Err(Refusal::OutOfBounds {
                    label: "n".into(),
                    value: n.to_string(),
                    reason: "100 or more".into(),
                }),
                Err(_) => Err(Refusal::NotAWholeNumber {
                    label: "n".into(),
                    text: text.into(),
                }),
            }
        }
        fn take_selected(&mut self, text: &str) {
            self.value = text.parse().unwrap_or(self.value);
        }
    }

    fn small() -> Small {
        Small {
            editor: FieldEditor::new(4),
            value: 7,
        }
    }

    #[test]
    fn a_value_is_checked_as_typed_and_taken_on_enter() {
        let mut f = small();
        f.begin_edit_with('1');
        assert_eq!(f.edit().unwrap().refusal, None);
        f.type_char('2');
        f.type_char('3');
        assert_eq!(
            f.edit()
                .unwrap()
                .refusal
                .as_ref()
                .map(Refusal::to_string)
                .as_deref(),
            Some("n = 123: 100 or more")
        );
        assert!(!f.commit(), "refused on Enter");
        assert_eq!(
            f.last_refusal().map(|(k, r)| (k, r.to_string())),
            Some(("n", "n = 123: 100 or more".to_string()))
        );
        assert!(f.is_editing(), "still typing after a refusal");
        f.backspace();
        assert!(f.commit());
        assert_eq!(f.value, 12);
        assert!(!f.is_editing());
        assert_eq!(f.last_refusal(), None, "a taken value clears the refusal");
    }

    #[test]
    fn control_characters_and_overlong_values_are_not_typed() {
        let mut f = small();
        f.begin_edit();
        assert_eq!(f.edit().unwrap().buffer, "7");
        for c in ['\u{1b}', '\n', '1', '2', '3', '4', '5'] {
            f.type_char(c);
        }
        assert_eq!(f.edit().unwrap().buffer, "7123", "at most 4 bytes");
        f.cancel_edit();
        assert_eq!(f.value, 7, "cancel keeps the old value");
        assert!(!f.commit(), "nothing to commit");
    }
}
