//! codec (being written)
pub fn decode() {} pub fn encode() {}
