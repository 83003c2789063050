//! Parsing of bus URLs (`socketcan:can0`, `virtual:bench`, `inproc:test`).

use std::{fmt, str::FromStr};

/// A parsed `--bus` URL.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BusUrl {
    /// `socketcan:IFACE`
    SocketCan(String),
    /// `virtual:NAME`
    Virtual(String),
    /// `inproc:NAME`
    InProc(String),
}

/// Why a bus URL was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BusUrlError {
    /// No `scheme:` prefix or an unknown one.
    #[error("unknown bus scheme in {0:?}: expected socketcan:IFACE, virtual:NAME or inproc:NAME")]
    Scheme(String),
    /// The name part is empty, too long or has characters outside `[A-Za-z0-9_.-]`.
    #[error("bad bus name {0:?}: 1..=15 characters of A-Z a-z 0-9 _ . -")]
    Name(String),
}

fn valid_name(name: &str) -> bool {
    // 15 = IFNAMSIZ - 1 on Linux; the same bound keeps virtual names short for iceoryx2 paths.
    (1..=15).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-' || b == b'.')
}

impl FromStr for BusUrl {
    type Err = BusUrlError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (scheme, name) = s
            .split_once(':')
            .ok_or_else(|| BusUrlError::Scheme(s.into()))?;
        if !valid_name(name) {
            return Err(BusUrlError::Name(name.into()));
        }
        match scheme {
            "socketcan" => Ok(Self::SocketCan(name.into())),
            "virtual" => Ok(Self::Virtual(name.into())),
            "inproc" => Ok(Self::InProc(name.into())),
            _ => Err(BusUrlError::Scheme(s.into())),
        }
    }
}

impl fmt::Display for BusUrl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::SocketCan(n) => write!(f, "socketcan:{n}"),
            Self::Virtual(n) => write!(f, "virtual:{n}"),
            Self::InProc(n) => write!(f, "inproc:{n}"),
        }
    }
}

impl BusUrl {
    /// The interface or bus name (`can0`, `bench`), as candump logs name the interface.
    pub fn name(&self) -> &str {
        match self {
            Self::SocketCan(n) | Self::Virtual(n) | Self::InProc(n) => n,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_refuses() {
        assert_eq!(
            "socketcan:vcan0".parse(),
            Ok(BusUrl::SocketCan("vcan0".into()))
        );
        assert_eq!("virtual:bench".parse(), Ok(BusUrl::Virtual("bench".into())));
        assert_eq!(
            "inproc:t1".parse::<BusUrl>().unwrap().to_string(),
            "inproc:t1"
        );
        assert!(matches!(
            "can0".parse::<BusUrl>(),
            Err(BusUrlError::Scheme(_))
        ));
        assert!(matches!(
            "tcp:x".parse::<BusUrl>(),
            Err(BusUrlError::Scheme(_))
        ));
        assert!(matches!(
            "virtual:".parse::<BusUrl>(),
            Err(BusUrlError::Name(_))
        ));
        assert!(matches!(
            "virtual:a/b".parse::<BusUrl>(),
            Err(BusUrlError::Name(_))
        ));
        assert!(matches!(
            "virtual:0123456789abcdef".parse::<BusUrl>(),
            Err(BusUrlError::Name(_))
        ));
    }
}
