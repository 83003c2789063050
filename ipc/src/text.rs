//! Fixed-size text for shared-memory messages (no pointers cross processes).

use iceoryx2::prelude::ZeroCopySend;

/// Up to 191 bytes of UTF-8, cut at a character boundary.
#[derive(Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct Text {
    len: u8,
    bytes: [u8; 191],
}

impl Text {
    /// Most bytes a text holds.
    pub const CAPACITY: usize = 191;

    /// `s` whole, or `None` when it is longer than the capacity (a path must not be cut).
    pub fn whole(s: &str) -> Option<Self> {
        (s.len() <= Self::CAPACITY).then(|| Self::new(s))
    }

    /// `s`, cut to the capacity at a character boundary.
    pub fn new(s: &str) -> Self {
        let mut end = s.len().min(Self::CAPACITY);
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        let mut bytes = [0u8; 191];
        bytes[..end].copy_from_slice(&s.as_bytes()[..end]);
        Self {
            len: end as u8,
            bytes,
        }
    }

    /// `value` as `Display` writes it, cut to the capacity at a character boundary; formats into
    /// the text's own bytes (no allocation: a cycle that trips may say why).
    pub fn display(value: &impl std::fmt::Display) -> Self {
        use std::fmt::Write as _;
        let mut t = Self::new("");
        // `write_str` below never fails: what does not fit is cut.
        let _ = write!(t, "{value}");
        t
    }

    /// The text (empty if the bytes are not UTF-8, which `new` never produces).
    pub fn as_str(&self) -> &str {
        let n = usize::from(self.len).min(Self::CAPACITY);
        std::str::from_utf8(&self.bytes[..n]).unwrap_or("")
    }
}

impl std::fmt::Write for Text {
    /// Appends what fits, cut at a character boundary; the rest is dropped.
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        let len = usize::from(self.len);
        let mut end = s.len().min(Self::CAPACITY - len);
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        self.bytes[len..len + end].copy_from_slice(&s.as_bytes()[..end]);
        self.len = (len + end) as u8;
        Ok(())
    }
}

impl Default for Text {
    fn default() -> Self {
        Self::new("")
    }
}

impl std::fmt::Debug for Text {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cuts_at_a_character_boundary() {
        let long = "ä".repeat(200);
        let t = Text::new(&long);
        assert!(t.as_str().len() <= Text::CAPACITY);
        assert!(t.as_str().chars().all(|c| c == 'ä'));
        assert_eq!(Text::new("trip: torque").as_str(), "trip: torque");
    }

    #[test]
    fn display_formats_in_place_and_cuts() {
        assert_eq!(
            Text::display(&format_args!("{} N m", 81.5)).as_str(),
            "81.5 N m"
        );
        let long = Text::display(&format_args!("{}", "ö".repeat(150)));
        assert!(long.as_str().len() <= Text::CAPACITY);
        assert!(long.as_str().chars().all(|c| c == 'ö'));
        assert_eq!(long.as_str().chars().count(), Text::CAPACITY / 2);
    }
}
