//! The subjects file beside the trials: one row per subject, plain CSV that Octave, Python, R and a
//! spreadsheet read and write as they are.
//!
//! ```text
//! id,sex,age_years,height_m,mass_kg,group,notes
//! s01,f,34,1.68,61.5,,
//! s02,m,41,1.82,80,,"right-handed; back pain 2019"
//! ```
//!
//! `id` and `sex` (`f`/`m`, or `female`/`male`) are required; the figures may be empty; `group` is a
//! free label for comparisons beyond sex. Every value is checked on reading, and a bad row is named
//! with its line and what is wrong with it. The paper compares the sexes (table 9: Mann-Whitney U
//! on per-subject medians) and flexion against extension within each (Wilcoxon signed-rank).

use std::io::{Read, Write};

use serde::{Deserialize, Serialize};

use super::report::Group;

/// Biological sex as the paper groups its subjects (table 9).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Sex {
    /// `f` or `female`.
    Female,
    /// `m` or `male`.
    Male,
}

impl Sex {
    /// The group name in reports.
    pub fn word(self) -> &'static str {
        match self {
            Sex::Female => "female",
            Sex::Male => "male",
        }
    }
}

/// One subject.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Subject {
    /// The id trials carry in `trial.json`.
    pub id: String,
    /// Sex.
    pub sex: Sex,
    /// Age, years.
    pub age_years: Option<f64>,
    /// Body height, m.
    pub height_m: Option<f64>,
    /// Body mass, kg.
    pub mass_kg: Option<f64>,
    /// A free group label.
    pub group: Option<String>,
    /// Free notes.
    pub notes: String,
}

/// Plausible ranges: outside them a value is a typing error, not a subject.
const AGE_YEARS: (f64, f64) = (1.0, 120.0);
const HEIGHT_M: (f64, f64) = (0.5, 2.5);
const MASS_KG: (f64, f64) = (10.0, 300.0);

/// Why a subjects file could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SubjectsError {
    /// Not readable CSV, or a column missing.
    #[error("line {line}: {message}")]
    Format {
        /// 1-based line.
        line: u64,
        /// What the CSV reader said.
        message: String,
    },
    /// A value out of its range or unknown.
    #[error("line {line}, {column}: {message}")]
    Value {
        /// 1-based line.
        line: u64,
        /// The column.
        column: &'static str,
        /// What is wrong.
        message: String,
    },
    /// An id given twice.
    #[error("line {line}: subject {id} is already on line {first_line}")]
    Duplicate {
        /// 1-based line of the second.
        line: u64,
        /// The id.
        id: String,
        /// 1-based line of the first.
        first_line: u64,
    },
}

#[derive(Deserialize)]
struct RawRow {
    id: String,
    sex: String,
    #[serde(default)]
    age_years: Option<String>,
    #[serde(default)]
    height_m: Option<String>,
    #[serde(default)]
    mass_kg: Option<String>,
    #[serde(default)]
    group: Option<String>,
    #[serde(default)]
    notes: Option<String>,
}

/// Reads and checks a subjects file.
pub fn read_subjects<R: Read>(reader: R) -> Result<Vec<Subject>, SubjectsError> {
    let mut csv = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(reader);
    let format_error = |e: csv::Error| SubjectsError::Format {
        line: e.position().map_or(1, |p| p.line()),
        message: e.to_string(),
    };
    let headers = csv.headers().map_err(format_error)?.clone();
    let mut out: Vec<(u64, Subject)> = Vec::new();
    for record in csv.records() {
        let record = record.map_err(format_error)?;
        let line = record.position().map_or(0, |p| p.line());
        let row: RawRow =
            record
                .deserialize(Some(&headers))
                .map_err(|e| SubjectsError::Format {
                    line,
                    message: e.to_string(),
                })?;
        let value_error = |column, message: String| SubjectsError::Value {
            line,
            column,
            message,
        };
        if row.id.is_empty() {
            return Err(value_error("id", "empty".into()));
        }
        if let Some((first_line, _)) = out.iter().find(|(_, s)| s.id == row.id) {
            return Err(SubjectsError::Duplicate {
                line,
                id: row.id,
                first_line: *first_line,
            });
        }
        let sex = match row.sex.to_ascii_lowercase().as_str() {
            "f" | "female" => Sex::Female,
            "m" | "male" => Sex::Male,
            other => {
                return Err(value_error(
                    "sex",
                    format!("{other:?}: write f or m (female or male)"),
                ));
            }
        };
        let number = |column, text: Option<String>, (lo, hi): (f64, f64)| {
            let Some(text) = text.filter(|t| !t.is_empty()) else {
                return Ok(None);
            };
            let v: f64 = text
                .parse()
                .map_err(|_| value_error(column, format!("{text:?} is not a number")))?;
            if !(lo..=hi).contains(&v) {
                return Err(value_error(column, format!("{v} is outside {lo} .. {hi}")));
            }
            Ok(Some(v))
        };
        let subject = Subject {
            age_years: number("age_years", row.age_years, AGE_YEARS)?,
            height_m: number("height_m", row.height_m, HEIGHT_M)?,
            mass_kg: number("mass_kg", row.mass_kg, MASS_KG)?,
            id: row.id,
            sex,
            group: row.group.filter(|g| !g.is_empty()),
            notes: row.notes.unwrap_or_default(),
        };
        out.push((line, subject));
    }
    Ok(out.into_iter().map(|(_, s)| s).collect())
}

/// The subjects file's name, in the folder that holds the trials.
pub const SUBJECTS_FILE: &str = "subjects.csv";

/// The columns of a subjects file, in the order they are written.
pub const COLUMNS: [&str; 7] = [
    "id",
    "sex",
    "age_years",
    "height_m",
    "mass_kg",
    "group",
    "notes",
];

impl Sex {
    /// The letter written in the file (`f`, `m`).
    pub fn letter(self) -> &'static str {
        match self {
            Sex::Female => "f",
            Sex::Male => "m",
        }
    }
}

/// A figure as the file holds it: empty when not known.
fn figure(v: Option<f64>) -> String {
    v.map_or_else(String::new, |v| v.to_string())
}

impl Subject {
    /// The row's fields in [`COLUMNS`] order, as written.
    pub fn fields(&self) -> [String; 7] {
        [
            self.id.clone(),
            self.sex.letter().to_string(),
            figure(self.age_years),
            figure(self.height_m),
            figure(self.mass_kg),
            self.group.clone().unwrap_or_default(),
            self.notes.clone(),
        ]
    }

    /// A subject from its fields in [`COLUMNS`] order, as typed: checked by the same rules and in
    /// the same words as a file (the error names the column).
    pub fn from_fields(fields: &[&str; 7]) -> Result<Self, SubjectsError> {
        let mut text = Vec::new();
        {
            let mut w = csv::Writer::from_writer(&mut text);
            let bad = |e: csv::Error| SubjectsError::Format {
                line: 2,
                message: e.to_string(),
            };
            w.write_record(COLUMNS).map_err(bad)?;
            w.write_record(fields).map_err(bad)?;
            w.flush().map_err(|e| SubjectsError::Format {
                line: 2,
                message: e.to_string(),
            })?;
        }
        let mut read = read_subjects(text.as_slice())?;
        read.pop().ok_or_else(|| SubjectsError::Format {
            line: 2,
            message: "no row".into(),
        })
    }
}

/// Writes a subjects file: the header and one row per subject, what [`read_subjects`] reads back.
pub fn write_subjects<W: Write>(writer: W, subjects: &[Subject]) -> std::io::Result<()> {
    let mut w = csv::Writer::from_writer(writer);
    w.write_record(COLUMNS)?;
    for s in subjects {
        w.write_record(s.fields())?;
    }
    w.flush()
}

/// `subject` into `subjects`: in place of the row with its id, else at the end.
pub fn upsert(subjects: &mut Vec<Subject>, subject: Subject) {
    match subjects.iter_mut().find(|s| s.id == subject.id) {
        Some(s) => *s = subject,
        None => subjects.push(subject),
    }
}

/// The two groups of the paper's comparison: female and male subjects.
pub fn groups_by_sex(subjects: &[Subject]) -> Vec<Group> {
    [Sex::Female, Sex::Male]
        .into_iter()
        .map(|sex| Group {
            name: sex.word().into(),
            subjects: subjects
                .iter()
                .filter(|s| s.sex == sex)
                .map(|s| s.id.clone())
                .collect(),
        })
        .collect()
}

/// One group per distinct `group` label, in the order the labels first appear; subjects without
/// a label belong to none.
pub fn groups_by_label(subjects: &[Subject]) -> Vec<Group> {
    let mut groups: Vec<Group> = Vec::new();
    for s in subjects {
        let Some(label) = s.group.as_deref().filter(|l| !l.is_empty()) else {
            continue;
        };
        match groups.iter_mut().find(|g| g.name == label) {
            Some(g) => g.subjects.push(s.id.clone()),
            None => groups.push(Group {
                name: label.to_string(),
                subjects: vec![s.id.clone()],
            }),
        }
    }
    groups
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_written_file_reads_back_and_a_row_replaces_its_id() {
        let text = "id,sex,age_years,height_m,mass_kg,group,notes\n\
                    s01,f,34,1.68,61.5,,\n\
                    s02,Male,,1.82,80,pilot,\"right-handed, back pain 2019\"\n";
        let mut s = read_subjects(text.as_bytes()).unwrap();
        let s03 = Subject::from_fields(&["s03", "m", "41", "", "80.5", "", "new"]).unwrap();
        upsert(&mut s, s03.clone());
        let s01 = Subject::from_fields(&["s01", "female", "35", "1.68", "61.5", "a", ""]).unwrap();
        upsert(&mut s, s01.clone());
        let mut out = Vec::new();
        write_subjects(&mut out, &s).unwrap();
        let back = read_subjects(out.as_slice()).unwrap();
        assert_eq!(back.len(), 3);
        assert_eq!(back[0], s01);
        assert_eq!(back[1], s[1]);
        assert_eq!(back[2], s03);
        let err = Subject::from_fields(&["s04", "x", "", "", "", "", ""]).unwrap_err();
        assert!(
            matches!(&err, SubjectsError::Value { column: "sex", .. }),
            "{err}"
        );
        let err = Subject::from_fields(&["s04", "f", "", "3", "", "", ""]).unwrap_err();
        assert!(err.to_string().contains("height_m: 3 is outside"), "{err}");
    }

    #[test]
    fn groups_by_label_keep_the_files_order_and_leave_unlabelled_subjects_out() {
        let text = "id,sex,age_years,height_m,mass_kg,group,notes\n\
                    s01,f,,,,patients,\n\
                    s02,m,,,,controls,\n\
                    s03,m,,,,,\n\
                    s04,f,,,,patients,\n";
        let g = groups_by_label(&read_subjects(text.as_bytes()).unwrap());
        assert_eq!(
            g,
            vec![
                Group {
                    name: "patients".into(),
                    subjects: vec!["s01".into(), "s04".into()]
                },
                Group {
                    name: "controls".into(),
                    subjects: vec!["s02".into()]
                },
            ]
        );
    }

    #[test]
    fn a_subjects_file_reads_with_empty_figures_and_quoted_notes() {
        let text = "id,sex,age_years,height_m,mass_kg,group,notes\n\
                    s01,f,34,1.68,61.5,,\n\
                    s02,Male,,1.82,80,pilot,\"right-handed, back pain 2019\"\n";
        let s = read_subjects(text.as_bytes()).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!((s[0].sex, s[0].age_years), (Sex::Female, Some(34.0)));
        assert_eq!(s[1].age_years, None);
        assert_eq!(s[1].group.as_deref(), Some("pilot"));
        assert_eq!(s[1].notes, "right-handed, back pain 2019");
        let g = groups_by_sex(&s);
        assert_eq!(
            (g[0].subjects.clone(), g[1].subjects.clone()),
            (vec!["s01".to_string()], vec!["s02".to_string()])
        );
    }

    #[test]
    fn bad_rows_are_named_with_line_and_column() {
        let head = "id,sex,age_years,height_m,mass_kg\n";
        let err = |body: &str| {
            read_subjects(format!("{head}{body}").as_bytes())
                .unwrap_err()
                .to_string()
        };
        assert_eq!(
            err("s01,x,30,1.7,70\n"),
            "line 2, sex: \"x\": write f or m (female or male)"
        );
        assert_eq!(
            err("s01,f,30,170,70\n"),
            "line 2, height_m: 170 is outside 0.5 .. 2.5"
        );
        assert_eq!(
            err("s01,f,thirty,1.7,70\n"),
            "line 2, age_years: \"thirty\" is not a number"
        );
        assert_eq!(
            err("s01,f,30,1.7,70\ns01,m,31,1.8,80\n"),
            "line 3: subject s01 is already on line 2"
        );
        assert!(err("s01\n").starts_with("line 2:"), "{}", err("s01\n"));
    }
}
