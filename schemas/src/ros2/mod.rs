//! ROS 2's wire format as rmw_zenoh writes it: CDR payloads ([`cdr`], [`msg`]) and the key
//! expressions, attachments and liveliness tokens ([`rmw`]).

pub mod cdr;
pub mod msg;
pub mod rmw;
