//! `--record-exclude TOPICS`: channels left out of a recording, named as Zenoh key expressions
//! (`lps/sim/**`, `lps/cameras/*/observations`). A pattern that starts with `/` names the
//! Foxglove channels (`/lps/robots`, `/lps/*/pose`), one without names the wire's and the fleet
//! core's (`lps/...`): `lps/robots/**` leaves out the robots' wire keys, not `/lps/robots`.

use zenoh::key_expr::OwnedKeyExpr;

/// The channels to leave out.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Exclude {
    patterns: Vec<(bool, OwnedKeyExpr)>,
}

impl Exclude {
    /// Parse `patterns`; a pattern that is not a key expression is named in the error.
    pub fn parse<S: AsRef<str>>(patterns: &[S]) -> Result<Exclude, String> {
        let mut out = Vec::new();
        for p in patterns {
            let p = p.as_ref();
            let (slash, rest) = match p.strip_prefix('/') {
                Some(rest) => (true, rest),
                None => (false, p),
            };
            let k = OwnedKeyExpr::autocanonize(rest.to_string()).map_err(|e| {
                format!("--record-exclude {p:?}: not a key expression (like lps/sim/** or /lps/*/pose): {e}")
            })?;
            out.push((slash, k));
        }
        Ok(Exclude { patterns: out })
    }

    /// Whether `topic` is left out.
    pub fn leaves_out(&self, topic: &str) -> bool {
        if self.patterns.is_empty() {
            return false;
        }
        let (slash, rest) = match topic.strip_prefix('/') {
            Some(rest) => (true, rest),
            None => (false, topic),
        };
        let Ok(k) = zenoh::key_expr::keyexpr::new(rest) else {
            return false;
        };
        self.patterns
            .iter()
            .any(|(s, p)| *s == slash && p.includes(k))
    }

    /// Whether nothing is left out.
    pub fn is_empty(&self) -> bool {
        self.patterns.is_empty()
    }

    /// The patterns, as given (canonized).
    pub fn patterns(&self) -> Vec<String> {
        self.patterns
            .iter()
            .map(|(s, p)| format!("{}{p}", if *s { "/" } else { "" }))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_leading_slash_tells_foxglove_channels_from_the_wire_s() {
        let e = Exclude::parse(&["lps/robots/**", "/lps/*/pose"]).unwrap();
        assert!(e.leaves_out("lps/robots/r1/odometry"));
        assert!(!e.leaves_out("/lps/robots"));
        assert!(e.leaves_out("/lps/r2/pose"));
        assert!(!e.leaves_out("/lps/r2/path"));
        assert!(!e.leaves_out("lps/fleet/inputs"));
    }

    #[test]
    fn a_pattern_that_is_not_a_key_expression_is_named() {
        let err = Exclude::parse(&["lps/#bad"]).unwrap_err();
        assert!(err.contains("lps/#bad"), "{err}");
    }
}
