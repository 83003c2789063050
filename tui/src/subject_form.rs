//! The subject's row of the subjects file (`subjects.csv` beside the trials), edited on the Setup
//! screen (U): sex, age, height, mass, group, notes, each checked as it is typed by the rules the
//! file is read with ([`analysis::subjects::Subject::from_fields`]). The form is pure; the shell
//! reads and writes the file.

use crate::refusal::Refusal;
use std::path::PathBuf;

use analysis::subjects::{Subject, SubjectsError};

use super::field_edit::{CheckedForm, FieldEditor};

/// One field: its label on the screen, its column in the file, its unit or hint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SubjectField {
    /// The label on the screen.
    pub label: &'static str,
    /// The column in the file.
    pub column: &'static str,
    /// Unit or what to type.
    pub hint: &'static str,
}

/// The fields after the id, in the file's column order.
pub const FIELDS: [SubjectField; 6] = [
    SubjectField {
        label: "sex",
        column: "sex",
        hint: "f or m",
    },
    SubjectField {
        label: "age",
        column: "age_years",
        hint: "years",
    },
    SubjectField {
        label: "height",
        column: "height_m",
        hint: "m",
    },
    SubjectField {
        label: "mass",
        column: "mass_kg",
        hint: "kg",
    },
    SubjectField {
        label: "group",
        column: "group",
        hint: "a label to compare by",
    },
    SubjectField {
        label: "notes",
        column: "notes",
        hint: "free text",
    },
];

/// Why the subjects file could not be read or written (the shell's, shown by the form).
#[derive(Debug, thiserror::Error)]
pub enum SubjectsFileError {
    /// The file is there but cannot be opened or read.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file does not read as a subjects file: it is left as it is.
    #[error("{}: {source}: fix it by hand; nothing is written until it reads", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong, with its line.
        source: SubjectsError,
    },
    /// The folder of the file cannot be made.
    #[error("cannot create {}: {source}", dir.display())]
    CreateDir {
        /// The folder.
        dir: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Writing, syncing or renaming the new file failed (the old one is left).
    #[error("cannot write {}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
}

/// What is known of the file's row for this subject.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RowState {
    /// The file is being read.
    Reading,
    /// The file has no row for the subject (or there is no file): a new row.
    New,
    /// The file's row, shown as it is.
    Found,
    /// The file could not be read (why, in words): nothing can be saved until it is fixed.
    Unreadable(String),
}

/// The subject's row as typed.
#[derive(Debug, Clone, PartialEq)]
pub struct SubjectForm {
    id: String,
    values: [String; 6],
    selected: usize,
    editor: FieldEditor,
    state: RowState,
}

/// Longest value typed into a field, bytes.
const MAX_LEN: usize = 120;

impl SubjectForm {
    /// An empty form for subject `id`, waiting for the file.
    pub fn new(id: &str) -> Self {
        Self {
            id: id.to_string(),
            values: Default::default(),
            selected: 0,
            editor: FieldEditor::new(MAX_LEN),
            state: RowState::Reading,
        }
    }

    /// The subject's id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// What is known of the file's row.
    pub fn state(&self) -> &RowState {
        &self.state
    }

    /// The fields with their values.
    pub fn fields(&self) -> impl Iterator<Item = (&SubjectField, &str)> {
        FIELDS.iter().zip(self.values.iter().map(String::as_str))
    }

    /// The selected field.
    pub fn selected(&self) -> usize {
        self.selected
    }

    /// Move the selection by `by` fields (clamped).
    pub fn move_selection(&mut self, by: isize) {
        self.selected = self
            .selected
            .saturating_add_signed(by)
            .min(FIELDS.len() - 1);
        self.editor.reset();
    }

    /// What reading the file gave: its subjects (the row of this id is shown), or why not.
    pub fn load(&mut self, read: Result<&[Subject], &SubjectsFileError>) {
        self.editor.reset();
        match read {
            Err(why) => self.state = RowState::Unreadable(why.to_string()),
            Ok(subjects) => match subjects.iter().find(|s| s.id == self.id) {
                Some(s) => {
                    let f = s.fields();
                    self.values = [1, 2, 3, 4, 5, 6].map(|i| f[i].clone());
                    self.state = RowState::Found;
                }
                None => self.state = RowState::New,
            },
        }
    }

    /// The row as it would be saved, checked as the file is.
    pub fn subject(&self) -> Result<Subject, Refusal> {
        self.with(None).map_err(words)
    }

    /// The row with `text` in field `at` (if given).
    fn with(&self, at: Option<(usize, &str)>) -> Result<Subject, SubjectsError> {
        let v = |i: usize| match at {
            Some((j, t)) if j == i => t.trim(),
            _ => self.values[i].trim(),
        };
        Subject::from_fields(&[&self.id, v(0), v(1), v(2), v(3), v(4), v(5)])
    }
}

/// A refusal in the form's words: the field's label, not the file's line.
fn words(e: SubjectsError) -> Refusal {
    match e {
        SubjectsError::Value {
            column, message, ..
        } => {
            let label = FIELDS
                .iter()
                .find(|f| f.column == column)
                .map_or(column, |f| f.label);
            Refusal::Field {
                label: label.into(),
                message,
            }
        }
        other => Refusal::Subject(other),
    }
}

impl CheckedForm for SubjectForm {
    fn editor(&self) -> &FieldEditor {
        &self.editor
    }

    fn editor_mut(&mut self) -> &mut FieldEditor {
        &mut self.editor
    }

    fn selected_key(&self) -> Option<String> {
        Some(FIELDS[self.selected].label.to_string())
    }

    fn selected_value(&self) -> Option<String> {
        Some(self.values[self.selected].clone())
    }

    /// The typed value alone is judged: a sex not yet given does not refuse the age.
    fn check_selected(&self, text: &str) -> Result<(), Refusal> {
        let mut probe = self.clone();
        if self.selected != 0 && probe.values[0].trim().is_empty() {
            probe.values[0] = "f".into();
        }
        match probe.with(Some((self.selected, text))) {
            Ok(_) => Ok(()),
            Err(e) => Err(words(e)),
        }
    }

    fn take_selected(&mut self, text: &str) {
        self.values[self.selected] = text.trim().to_string();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_row_is_loaded_checked_as_typed_and_built() {
        let mut f = SubjectForm::new("s02");
        assert_eq!(f.state(), &RowState::Reading);
        let file = analysis::subjects::read_subjects(
            "id,sex,age_years,height_m,mass_kg,group,notes\ns02,m,41,1.82,80,pilot,\n".as_bytes(),
        )
        .unwrap();
        f.load(Ok(&file));
        assert_eq!(f.state(), &RowState::Found);
        assert_eq!(f.subject().unwrap(), file[0]);
        // The height typed in centimetres is refused as typed, naming the field.
        f.move_selection(2);
        f.begin_edit_with('1');
        for c in "82".chars() {
            f.type_char(c);
        }
        let why = f.edit().unwrap().refusal.clone().unwrap().to_string();
        assert_eq!(why, "height: 182 is outside 0.5 .. 2.5");
        assert!(!f.commit());
        f.cancel_edit();
        // A new subject: the age is accepted before the sex is given; the row needs the sex.
        let mut n = SubjectForm::new("s09");
        n.load(Ok(&file));
        assert_eq!(n.state(), &RowState::New);
        n.move_selection(1);
        n.begin_edit_with('3');
        n.type_char('0');
        assert!(n.commit());
        assert!(n.subject().unwrap_err().to_string().starts_with("sex: "));
        n.move_selection(-1);
        n.begin_edit_with('f');
        assert!(n.commit());
        assert_eq!(n.subject().unwrap().age_years, Some(30.0));
    }
}
