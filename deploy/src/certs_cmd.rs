//! `lps certs init --out DIR` and `lps certs issue --ca DIR --role ROLE --name NAME --out DIR`:
//! the site's private CA and its roles' certificates (see the `certs` crate).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use certs::{Request, Role, Validity};

#[derive(Debug, clap::Subcommand)]
pub enum CertsCommand {
    /// Make a private CA: DIR/ca.pem (trusted by every router and client) and DIR/ca.key
    /// (keep it off the hosts). An existing CA is not replaced.
    Init {
        /// The CA's directory (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// How long the CA is valid.
        #[arg(long, default_value_t = certs::DEFAULT_CA_DAYS)]
        days: u32,
    },
    /// Issue a role's certificate, signed by the CA: OUT/ROLE-NAME.pem and OUT/ROLE-NAME.key,
    /// common name ROLE-NAME (the routers' access control names it).
    Issue {
        /// The CA's directory (`lps certs init --out`).
        #[arg(long, value_name = "DIR")]
        ca: PathBuf,
        /// fleet, edge, robot, operator or router.
        #[arg(long)]
        role: String,
        /// The robot's id, the edge's or router's name, the operator's.
        #[arg(long)]
        name: String,
        /// Where the certificate and its key are written (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// A host name or address the holder answers as (repeat; a router's clients check it
        /// against the address they connect to).
        #[arg(long = "host", value_name = "HOST")]
        hosts: Vec<String>,
        /// How long the certificate is valid.
        #[arg(long, default_value_t = certs::DEFAULT_DAYS)]
        days: u32,
    },
}

pub fn run(cmd: CertsCommand) -> Result<ExitCode> {
    match cmd {
        CertsCommand::Init { out, days } => {
            let ca = certs::init(&out, Validity::days_from_now(days)?)?;
            println!("{} (valid {days} days)", ca.display());
        }
        CertsCommand::Issue {
            ca,
            role,
            name,
            out,
            hosts,
            days,
        } => {
            let role: Role = role.parse().map_err(anyhow::Error::msg)?;
            let req = Request {
                role,
                name,
                hosts,
                validity: Validity::days_from_now(days)?,
            };
            let issued = certs::issue(&ca, &req, &out)?;
            println!(
                "{} and {}: common name {}, valid until {}",
                issued.cert.display(),
                issued.key.display(),
                issued.common_name,
                issued.not_after.date()
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
