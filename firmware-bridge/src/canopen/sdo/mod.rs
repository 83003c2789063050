//! SDO (CiA 301 §7.2.4): the frame codec both ways, the abort codes, and the client.

pub mod abort;
pub mod client;
pub mod codec;

pub use abort::AbortCode;
pub use client::{
    DEFAULT_SDO_TIMEOUT, ProtocolError, SdoClient, SdoDone, SdoError, SdoEvent, SdoOp, TransferId,
};
pub use codec::{InitData, SdoFrameError, SdoRequest, SdoResponse, Segment};

#[cfg(test)]
mod tests;
