//! `cmar certs`: the deployment's certificates, made with rcgen. `init` makes a CA
//! (`ca.pem`, `ca.key`) in a directory; `issue NAME` makes `NAME.pem` and `NAME.key`
//! signed by it, with NAME as the common name (what the access-control rules match) and
//! as a DNS name, plus `localhost`, 127.0.0.1 and any `--host`, and a password for
//! zenoh's user/password authentication on top of TLS: `NAME.password` for the identity,
//! and a `NAME:password` line in `users.txt`, the router's dictionary. Keys and passwords
//! are written readable by their owner only. Nothing is overwritten.
//!
//! The CA is re-made for each issue from its saved key and its fixed name: the issuer a
//! certificate names is the CA's name and key, so the certificates verify against the
//! `ca.pem` that `init` wrote.

use std::net::IpAddr;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use rcgen::{
    BasicConstraints, Certificate, CertificateParams, DistinguishedName, DnType,
    ExtendedKeyUsagePurpose, IsCa, KeyPair, KeyUsagePurpose, SanType,
};

/// The CA's common name.
const CA_NAME: &str = "cmar deployment CA";
/// Certificates are valid this many days from their making.
const VALID_DAYS: i64 = 825;

#[derive(clap::Subcommand, Debug)]
pub enum CertsCommand {
    /// Make the deployment's CA in DIR (ca.pem, ca.key).
    #[command(after_help = "Example: cmar certs init --dir certs")]
    Init {
        #[arg(long, default_value = "certs")]
        dir: PathBuf,
    },
    /// Issue NAME.pem and NAME.key signed by DIR's CA; NAME is the identity the
    /// access-control rules know (robot, laptop, gateway).
    #[command(after_help = "Example: cmar certs issue robot --dir certs --host fetch1.local")]
    Issue {
        name: String,
        #[arg(long, default_value = "certs")]
        dir: PathBuf,
        /// Extra DNS names or IP addresses the certificate is valid for.
        #[arg(long)]
        host: Vec<String>,
    },
}

pub fn run(cmd: &CertsCommand) -> Result<()> {
    match cmd {
        CertsCommand::Init { dir } => {
            init(dir)?;
            println!("CA written to {}", dir.join("ca.pem").display());
        }
        CertsCommand::Issue { name, dir, host } => {
            let (cert, _) = issue(dir, name, host)?;
            println!("{name}: {}", cert.display());
        }
    }
    Ok(())
}

fn validity(p: &mut CertificateParams) {
    let now = time::OffsetDateTime::now_utc();
    p.not_before = now - time::Duration::days(1);
    p.not_after = now + time::Duration::days(VALID_DAYS);
}

fn ca_params() -> CertificateParams {
    let mut p = CertificateParams::default();
    let mut dn = DistinguishedName::new();
    dn.push(DnType::CommonName, CA_NAME);
    dn.push(DnType::OrganizationName, "cmar");
    p.distinguished_name = dn;
    p.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    p.key_usages = vec![
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::CrlSign,
        KeyUsagePurpose::DigitalSignature,
    ];
    validity(&mut p);
    p
}

/// Writes `text` to a new file; `secret` makes it owner-only.
fn write_new(path: &Path, text: &str, secret: bool) -> Result<()> {
    use std::io::Write as _;
    let mut opts = std::fs::OpenOptions::new();
    opts.write(true).create_new(true);
    #[cfg(unix)]
    if secret {
        use std::os::unix::fs::OpenOptionsExt as _;
        opts.mode(0o600);
    }
    let mut f = opts.open(path).with_context(|| {
        if path.exists() {
            format!("{} exists: refusing to overwrite it", path.display())
        } else {
            format!("creating {}", path.display())
        }
    })?;
    f.write_all(text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

/// The router's user/password dictionary in a certs directory.
pub const USERS: &str = "users.txt";

/// 32 hex digits from the operating system's random source.
fn new_password() -> Result<String> {
    let mut bytes = [0u8; 16];
    getrandom::getrandom(&mut bytes).map_err(|e| anyhow::anyhow!("random bytes: {e}"))?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// Appends `line` to `path`, made owner-readable only if new.
fn append_secret(path: &Path, line: &str) -> Result<()> {
    use std::io::Write as _;
    let mut opts = std::fs::OpenOptions::new();
    opts.append(true).create(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt as _;
        opts.mode(0o600);
    }
    opts.open(path)
        .and_then(|mut f| f.write_all(line.as_bytes()))
        .with_context(|| format!("writing {}", path.display()))
}

/// Makes the CA in `dir`.
pub fn init(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let key = KeyPair::generate().context("generating the CA key")?;
    let cert = ca_params()
        .self_signed(&key)
        .context("signing the CA certificate")?;
    write_new(&dir.join("ca.key"), &key.serialize_pem(), true)?;
    write_new(&dir.join("ca.pem"), &cert.pem(), false)
}

/// The CA of `dir`, re-made from its key.
fn load_ca(dir: &Path) -> Result<(Certificate, KeyPair)> {
    let path = dir.join("ca.key");
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "reading {} (make the CA first: cmar certs init --dir {})",
            path.display(),
            dir.display()
        )
    })?;
    let key = KeyPair::from_pem(&text).with_context(|| format!("{}: not a key", path.display()))?;
    let cert = ca_params()
        .self_signed(&key)
        .context("re-making the CA certificate")?;
    Ok((cert, key))
}

/// Issues `name`'s certificate and key in `dir`; returns their paths.
pub fn issue(dir: &Path, name: &str, hosts: &[String]) -> Result<(PathBuf, PathBuf)> {
    let plain = !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if !plain {
        bail!("certificate name {name:?}: use letters, digits, '-' and '_'");
    }
    let (ca, ca_key) = load_ca(dir)?;
    let mut p = CertificateParams::default();
    let mut dn = DistinguishedName::new();
    dn.push(DnType::CommonName, name);
    dn.push(DnType::OrganizationName, "cmar");
    p.distinguished_name = dn;
    let mut sans = vec![
        name.to_string(),
        "localhost".to_string(),
        "127.0.0.1".to_string(),
    ];
    sans.extend(hosts.iter().cloned());
    for s in sans {
        let san = match s.parse::<IpAddr>() {
            Ok(ip) => SanType::IpAddress(ip),
            Err(_) => SanType::DnsName(
                s.clone()
                    .try_into()
                    .with_context(|| format!("{s:?} is not a DNS name"))?,
            ),
        };
        p.subject_alt_names.push(san);
    }
    p.key_usages = vec![
        KeyUsagePurpose::DigitalSignature,
        KeyUsagePurpose::KeyEncipherment,
    ];
    p.extended_key_usages = vec![
        ExtendedKeyUsagePurpose::ServerAuth,
        ExtendedKeyUsagePurpose::ClientAuth,
    ];
    p.use_authority_key_identifier_extension = true;
    validity(&mut p);
    let key = KeyPair::generate().context("generating the key")?;
    let cert = p
        .signed_by(&key, &ca, &ca_key)
        .with_context(|| format!("signing {name}'s certificate"))?;
    let (cert_path, key_path) = (
        dir.join(format!("{name}.pem")),
        dir.join(format!("{name}.key")),
    );
    write_new(&key_path, &key.serialize_pem(), true)?;
    write_new(&cert_path, &cert.pem(), false)?;
    let password = new_password()?;
    write_new(
        &dir.join(format!("{name}.password")),
        &format!("{password}\n"),
        true,
    )?;
    append_secret(&dir.join(USERS), &format!("{name}:{password}\n"))?;
    Ok((cert_path, key_path))
}
