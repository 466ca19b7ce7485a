//! A site's private certificate authority and the certificates of its roles (`lps certs`), for
//! Zenoh's TLS links with client certificates (mutual TLS, `deploy/zenoh/tls/`).
//!
//! `init` makes the CA: `ca.pem` (its self-signed certificate, what every router and client
//! trusts) and `ca.key` (its private key, readable by its owner only; keep it off the hosts).
//! `issue` signs a role's certificate with it: `{role}-{name}.pem` and `{role}-{name}.key`, the
//! common name `{role}-{name}` (`robot-r1`, `fleet-main`, `router-f1`): the routers' access
//! control names its subjects by it (`cert_common_names`). Keys are ECDSA P-256; every
//! certificate may serve and connect (a router does both), its subject alternative names are
//! the hosts it answers as (`--host`; a client verifies its router's name against them).

use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use thiserror::Error;
use time::{Duration, OffsetDateTime};

/// The CA's certificate in its directory.
pub const CA_CERT: &str = "ca.pem";
/// The CA's private key in its directory.
pub const CA_KEY: &str = "ca.key";
/// The CA's common name.
pub const CA_NAME: &str = "LPS site CA";
/// A certificate's life when none is asked (a year; the CA's: ten).
pub const DEFAULT_DAYS: u32 = 365;
pub const DEFAULT_CA_DAYS: u32 = 3650;

/// Why a certificate was not made.
#[derive(Debug, Error)]
pub enum CertError {
    #[error(
        "{path} exists: a new CA would leave every certificate the old one signed untrusted; remove it first to start over"
    )]
    CaExists { path: String },
    #[error("{path}: {cause}")]
    Io { path: String, cause: std::io::Error },
    #[error("{path}: not a CA this command can sign with: {message}")]
    Ca { path: String, message: String },
    #[error("--name {name:?}: {why}")]
    BadName { name: String, why: &'static str },
    #[error("--host {host:?}: not a host name or an IP address")]
    BadHost { host: String },
    #[error("--days {days}: give 1 or more")]
    BadDays { days: u32 },
    #[error("{0}")]
    Make(#[from] rcgen::Error),
}

/// A role that holds a certificate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    Fleet,
    Edge,
    Robot,
    Operator,
    Router,
}

impl Role {
    pub const ALL: [Role; 5] = [
        Role::Fleet,
        Role::Edge,
        Role::Robot,
        Role::Operator,
        Role::Router,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Role::Fleet => "fleet",
            Role::Edge => "edge",
            Role::Robot => "robot",
            Role::Operator => "operator",
            Role::Router => "router",
        }
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Role {
    type Err = String;
    fn from_str(s: &str) -> Result<Role, String> {
        Role::ALL
            .into_iter()
            .find(|r| r.name() == s)
            .ok_or_else(|| format!("{s:?}: a role is fleet, edge, robot, operator or router"))
    }
}

/// The common name of `role`'s certificate for `name`: `robot-r1`.
pub fn common_name(role: Role, name: &str) -> String {
    format!("{role}-{name}")
}

/// When a certificate is valid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Validity {
    pub not_before: OffsetDateTime,
    pub not_after: OffsetDateTime,
}

impl Validity {
    /// From an hour ago (clocks that lag a little still take it) for `days` days.
    pub fn days_from_now(days: u32) -> Result<Validity, CertError> {
        if days == 0 {
            return Err(CertError::BadDays { days });
        }
        let now = OffsetDateTime::now_utc();
        Ok(Validity {
            not_before: now - Duration::hours(1),
            not_after: now + Duration::days(i64::from(days)),
        })
    }
}

/// A certificate to issue.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Request {
    pub role: Role,
    /// The robot's id, the edge's host, the router's id, the operator's name.
    pub name: String,
    /// The host names and addresses it answers as (its subject alternative names).
    pub hosts: Vec<String>,
    pub validity: Validity,
}

/// What was written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Issued {
    pub cert: PathBuf,
    pub key: PathBuf,
    pub common_name: String,
    pub not_after: OffsetDateTime,
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> CertError + '_ {
    move |cause| CertError::Io {
        path: path.display().to_string(),
        cause,
    }
}

/// Write `text` to `path`, readable by its owner only when `private`.
fn write_file(path: &Path, text: &str, private: bool) -> Result<(), CertError> {
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    #[cfg(unix)]
    if private {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(0o600);
    }
    #[cfg(not(unix))]
    let _ = private;
    let mut f = options.open(path).map_err(io_error(path))?;
    f.write_all(text.as_bytes()).map_err(io_error(path))
}

/// Make a CA in `dir` (created if missing): `ca.pem` and `ca.key`. An existing CA is not
/// replaced.
pub fn init(dir: &Path, validity: Validity) -> Result<PathBuf, CertError> {
    let (cert_path, key_path) = (dir.join(CA_CERT), dir.join(CA_KEY));
    for p in [&cert_path, &key_path] {
        if p.exists() {
            return Err(CertError::CaExists {
                path: p.display().to_string(),
            });
        }
    }
    std::fs::create_dir_all(dir).map_err(io_error(dir))?;
    let mut params = CertificateParams::new(Vec::<String>::new())?;
    params.distinguished_name.push(DnType::CommonName, CA_NAME);
    params.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    params.key_usages = vec![
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::CrlSign,
        KeyUsagePurpose::DigitalSignature,
    ];
    params.not_before = validity.not_before;
    params.not_after = validity.not_after;
    let key = KeyPair::generate()?;
    let cert = params.self_signed(&key)?;
    write_file(&key_path, &key.serialize_pem(), true)?;
    write_file(&cert_path, &cert.pem(), false)?;
    Ok(cert_path)
}

/// A name fit for a file, a common name and an access-control subject.
fn check_name(name: &str) -> Result<(), CertError> {
    let bad = |why| {
        Err(CertError::BadName {
            name: name.to_string(),
            why,
        })
    };
    if name.is_empty() || name.len() > 63 {
        return bad("give 1 to 63 characters");
    }
    if !name
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_' || b == b'.')
    {
        return bad("use letters, digits, '-', '_' and '.' only");
    }
    Ok(())
}

/// Sign `req` with the CA in `ca_dir`, into `out` (created if missing):
/// `{role}-{name}.pem` and `{role}-{name}.key`, replacing an older pair (a renewal).
pub fn issue(ca_dir: &Path, req: &Request, out: &Path) -> Result<Issued, CertError> {
    check_name(&req.name)?;
    let (ca_cert_path, ca_key_path) = (ca_dir.join(CA_CERT), ca_dir.join(CA_KEY));
    let ca_pem = std::fs::read_to_string(&ca_cert_path).map_err(io_error(&ca_cert_path))?;
    let ca_key_pem = std::fs::read_to_string(&ca_key_path).map_err(io_error(&ca_key_path))?;
    let ca_key = KeyPair::from_pem(&ca_key_pem).map_err(|e| CertError::Ca {
        path: ca_key_path.display().to_string(),
        message: e.to_string(),
    })?;
    let issuer = Issuer::from_ca_cert_pem(&ca_pem, ca_key).map_err(|e| CertError::Ca {
        path: ca_cert_path.display().to_string(),
        message: e.to_string(),
    })?;
    let cn = common_name(req.role, &req.name);
    let mut params = CertificateParams::new(req.hosts.clone()).map_err(|_| {
        let host = req
            .hosts
            .iter()
            .find(|h| CertificateParams::new(vec![h.to_string()]).is_err())
            .cloned()
            .unwrap_or_default();
        CertError::BadHost { host }
    })?;
    params
        .distinguished_name
        .push(DnType::CommonName, cn.as_str());
    params.is_ca = IsCa::ExplicitNoCa;
    params.key_usages = vec![
        KeyUsagePurpose::DigitalSignature,
        KeyUsagePurpose::KeyEncipherment,
    ];
    params.extended_key_usages = vec![
        ExtendedKeyUsagePurpose::ServerAuth,
        ExtendedKeyUsagePurpose::ClientAuth,
    ];
    params.use_authority_key_identifier_extension = true;
    params.not_before = req.validity.not_before;
    params.not_after = req.validity.not_after;
    let key = KeyPair::generate()?;
    let cert = params.signed_by(&key, &issuer)?;
    std::fs::create_dir_all(out).map_err(io_error(out))?;
    let (cert_path, key_path) = (out.join(format!("{cn}.pem")), out.join(format!("{cn}.key")));
    write_file(&key_path, &key.serialize_pem(), true)?;
    write_file(&cert_path, &cert.pem(), false)?;
    Ok(Issued {
        cert: cert_path,
        key: key_path,
        common_name: cn,
        not_after: req.validity.not_after,
    })
}

/// A client's TLS files, as its Zenoh config names them (`transport/link/tls/...`).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ClientFiles {
    pub root_ca_certificate: Option<PathBuf>,
    pub connect_certificate: Option<PathBuf>,
    pub enable_mtls: bool,
}

/// Why a router would refuse a client with `files`, as far as the client's own files tell:
/// no certificate, one that cannot be read, one that is out of its validity at `now`, one not
/// signed by the CA the client trusts (the site's). `None` when they look right.
pub fn diagnose(files: &ClientFiles, now: OffsetDateTime) -> Option<String> {
    let Some(cert_path) = &files.connect_certificate else {
        return Some(if files.enable_mtls {
            "no certificate of its own is configured (transport/link/tls/connect_certificate); make one with `lps certs issue`".to_string()
        } else {
            "it has no certificate of its own (enable_mtls is off): the routers of an LPS site refuse clients without one (`lps certs issue`)".to_string()
        });
    };
    let name = cert_path.display();
    let pem = match std::fs::read(cert_path) {
        Ok(p) => p,
        Err(e) => return Some(format!("its certificate {name}: {e}")),
    };
    let Ok((_, pem)) = x509_parser::pem::parse_x509_pem(&pem) else {
        return Some(format!("its certificate {name} is not a PEM certificate"));
    };
    let Ok(cert) = pem.parse_x509() else {
        return Some(format!(
            "its certificate {name} is not an X.509 certificate"
        ));
    };
    let validity = cert.validity();
    let (from, until) = (
        validity.not_before.to_datetime(),
        validity.not_after.to_datetime(),
    );
    if now > until {
        return Some(format!(
            "its certificate {name} ({}) expired on {} ({} days ago): issue a new one with `lps certs issue`",
            cert.subject(),
            until.date(),
            (now - until).whole_days()
        ));
    }
    if now < from {
        return Some(format!(
            "its certificate {name} ({}) is not valid before {}: is this host's clock right?",
            cert.subject(),
            from
        ));
    }
    let ca_path = files.root_ca_certificate.as_ref()?;
    let ca_pem = std::fs::read(ca_path).ok()?;
    let (_, ca_pem) = x509_parser::pem::parse_x509_pem(&ca_pem).ok()?;
    let ca = ca_pem.parse_x509().ok()?;
    if cert.verify_signature(Some(ca.public_key())).is_err() {
        return Some(format!(
            "its certificate {name} ({}) is not signed by the CA it trusts, {} ({}): the site's routers trust only that CA",
            cert.subject(),
            ca_path.display(),
            ca.subject()
        ));
    }
    None
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_ca_is_not_replaced_and_names_are_checked() {
        let dir = tempfile::tempdir().unwrap();
        let ca = dir.path().join("ca");
        init(&ca, Validity::days_from_now(10).unwrap()).unwrap();
        let again = init(&ca, Validity::days_from_now(10).unwrap()).unwrap_err();
        assert!(again.to_string().contains("ca.pem exists"), "{again}");
        let req = |name: &str| Request {
            role: Role::Robot,
            name: name.to_string(),
            hosts: vec![],
            validity: Validity::days_from_now(1).unwrap(),
        };
        let issued = issue(&ca, &req("r1"), dir.path()).unwrap();
        assert_eq!(issued.common_name, "robot-r1");
        assert!(issued.cert.ends_with("robot-r1.pem"));
        let bad = issue(&ca, &req("r1/../x"), dir.path()).unwrap_err();
        assert!(bad.to_string().contains("--name"), "{bad}");
        assert!(Validity::days_from_now(0).is_err());
        assert_eq!("robot".parse::<Role>(), Ok(Role::Robot));
        assert!(
            "wizard"
                .parse::<Role>()
                .unwrap_err()
                .contains("fleet, edge")
        );
    }

    #[test]
    fn a_client_s_own_files_tell_why_a_router_refuses_it() {
        let dir = tempfile::tempdir().unwrap();
        let (site, other) = (dir.path().join("site"), dir.path().join("other"));
        init(&site, Validity::days_from_now(10).unwrap()).unwrap();
        init(&other, Validity::days_from_now(10).unwrap()).unwrap();
        let req = Request {
            role: Role::Fleet,
            name: "main".into(),
            hosts: vec![],
            validity: Validity::days_from_now(5).unwrap(),
        };
        let good = issue(&site, &req, &site).unwrap();
        let foreign = issue(&other, &req, &other).unwrap();
        let files = |cert: Option<&Path>| ClientFiles {
            root_ca_certificate: Some(site.join(CA_CERT)),
            connect_certificate: cert.map(Path::to_path_buf),
            enable_mtls: true,
        };
        let now = OffsetDateTime::now_utc();
        assert_eq!(diagnose(&files(Some(&good.cert)), now), None);
        let why = diagnose(&files(Some(&foreign.cert)), now).unwrap();
        assert!(why.contains("not signed by the CA it trusts"), "{why}");
        let why = diagnose(&files(Some(&good.cert)), now + Duration::days(7)).unwrap();
        assert!(
            why.contains("expired on") && why.contains("(2 days ago)"),
            "{why}"
        );
        let why = diagnose(&files(None), now).unwrap();
        assert!(why.contains("no certificate"), "{why}");
        let why = diagnose(&files(Some(&site.join("missing.pem"))), now).unwrap();
        assert!(why.contains("missing.pem"), "{why}");
    }

    #[cfg(unix)]
    #[test]
    fn keys_are_readable_by_their_owner_only() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        init(dir.path(), Validity::days_from_now(10).unwrap()).unwrap();
        let mode = std::fs::metadata(dir.path().join(CA_KEY))
            .unwrap()
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o600);
    }
}
