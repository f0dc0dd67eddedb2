//! `srs-bridge certs --out DIR --station a=10.0.0.1 --station b`: a test CA, a certificate and key
//! per station (common name = station name, so that Zenoh's access control can name it), a
//! password per station and the dictionary of all of them, for `[tls]` and `[auth]`.
//!
//! Every key and password file is created 0600 with `O_EXCL` (an existing file is never
//! overwritten or followed), in a directory owned by this user that nobody else may write.

use anyhow::{Context, Result, anyhow, bail};
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use srs_bridge::keys::validate_station;
use std::io::{Read, Write};
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct CertsArgs {
    /// Directory for the files (created 0700 if missing; must not hold them already).
    #[arg(long)]
    out: PathBuf,
    /// A station: `NAME` or `NAME=HOST[,HOST…]`, the hosts (IP addresses or DNS names) other
    /// stations dial it at, written into its certificate for `verify_name`. Repeat per station.
    #[arg(long = "station", required = true)]
    stations: Vec<String>,
    /// Common name of the CA.
    #[arg(long, default_value = "SRS bridge test CA")]
    ca_name: String,
    /// Validity of the certificates, days.
    #[arg(long, default_value_t = 365)]
    days: u32,
}

struct Station {
    name: String,
    hosts: Vec<String>,
}

fn parse_station(s: &str) -> Result<Station> {
    let (name, hosts) = match s.split_once('=') {
        Some((n, h)) => (n, h.split(',').map(str::trim).map(str::to_owned).collect()),
        None => (s, Vec::new()),
    };
    validate_station(name).map_err(|e| anyhow!("--station {s:?}: {e}"))?;
    let hosts: Vec<String> = hosts;
    if hosts.iter().any(String::is_empty) {
        bail!("--station {s:?}: an empty host");
    }
    Ok(Station {
        name: name.to_owned(),
        hosts,
    })
}

/// The output directory: made 0700, or an existing one owned by us that others cannot write.
fn out_dir(dir: &Path) -> Result<()> {
    match std::fs::DirBuilder::new().mode(0o700).create(dir) {
        Ok(()) => return Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(e).with_context(|| format!("creating {}", dir.display())),
    }
    let m = std::fs::symlink_metadata(dir).with_context(|| format!("{}", dir.display()))?;
    // SAFETY: geteuid has no preconditions.
    let me = unsafe { libc::geteuid() };
    if !m.is_dir() {
        bail!(
            "{}: not a directory (a symlink is not followed)",
            dir.display()
        );
    }
    if m.uid() != me || m.mode() & 0o022 != 0 {
        bail!(
            "{}: owned by uid {} with mode {:04o}; it must be this user's (uid {me}) and writable by nobody else",
            dir.display(),
            m.uid(),
            m.mode() & 0o7777
        );
    }
    Ok(())
}

/// Writes a new file, owner-only when `private`; refuses an existing one.
fn write_new(path: &Path, text: &str, private: bool) -> Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(if private { 0o600 } else { 0o644 })
        .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
        .open(path)
        .with_context(|| format!("creating {} (it must not exist yet)", path.display()))?;
    f.write_all(text.as_bytes())
        .and_then(|()| f.sync_all())
        .with_context(|| format!("writing {}", path.display()))
}

/// 24 random bytes from the kernel, hex: a password nobody types.
fn password() -> Result<String> {
    let mut b = [0u8; 24];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut b))
        .context("reading /dev/urandom")?;
    Ok(b.iter().map(|x| format!("{x:02x}")).collect())
}

/// Valid from yesterday (clocks differ between stations) for `days` days.
fn validity(p: &mut CertificateParams, days: u32) {
    let today = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() / 86_400) as i64;
    let (y, m, d) = civil(today - 1);
    p.not_before = rcgen::date_time_ymd(y, m, d);
    let (y, m, d) = civil(today + i64::from(days));
    p.not_after = rcgen::date_time_ymd(y, m, d);
}

/// Days since 1970-01-01 to (year, month, day) in the proleptic Gregorian calendar.
fn civil(days: i64) -> (i32, u8, u8) {
    // Howard Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u8;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u8;
    let y = (yoe + era * 400 + i64::from(m <= 2)) as i32;
    (y, m, d)
}

pub fn run(a: &CertsArgs) -> Result<()> {
    let stations: Vec<Station> = a
        .stations
        .iter()
        .map(|s| parse_station(s))
        .collect::<Result<_>>()?;
    for (i, s) in stations.iter().enumerate() {
        if stations[..i].iter().any(|t| t.name == s.name) {
            bail!("--station {}: named twice", s.name);
        }
    }
    if a.days == 0 {
        bail!("--days must be at least 1");
    }
    out_dir(&a.out)?;
    // Refuse before writing anything, rather than leave half a set.
    let mut names = vec![
        "ca.pem".to_owned(),
        "ca.key".to_owned(),
        "passwords".to_owned(),
    ];
    for s in &stations {
        for ext in ["pem", "key", "password"] {
            names.push(format!("{}.{ext}", s.name));
        }
    }
    for n in &names {
        let p = a.out.join(n);
        if std::fs::symlink_metadata(&p).is_ok() {
            bail!(
                "{} exists already: give an empty --out directory",
                p.display()
            );
        }
    }

    let ca_key = KeyPair::generate().context("generating the CA key")?;
    let mut ca = CertificateParams::new(Vec::<String>::new()).context("CA parameters")?;
    ca.distinguished_name.push(DnType::CommonName, &a.ca_name);
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    validity(&mut ca, a.days);
    let ca_cert = ca.self_signed(&ca_key).context("signing the CA")?;
    write_new(&a.out.join("ca.pem"), &ca_cert.pem(), false)?;
    write_new(&a.out.join("ca.key"), &ca_key.serialize_pem(), true)?;
    let issuer = Issuer::new(ca, ca_key);

    let mut dictionary = String::new();
    for s in &stations {
        let key =
            KeyPair::generate().with_context(|| format!("generating the key of {}", s.name))?;
        let names = if s.hosts.is_empty() {
            vec![s.name.clone()]
        } else {
            s.hosts.clone()
        };
        let mut p = CertificateParams::new(names).with_context(|| {
            format!("--station {}: a host is no IP address or DNS name", s.name)
        })?;
        p.distinguished_name.push(DnType::CommonName, &s.name);
        p.is_ca = IsCa::ExplicitNoCa;
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        // Each station both listens (server) and dials (client).
        p.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        validity(&mut p, a.days);
        let cert = p
            .signed_by(&key, &issuer)
            .with_context(|| format!("signing the certificate of {}", s.name))?;
        let pw = password()?;
        write_new(&a.out.join(format!("{}.pem", s.name)), &cert.pem(), false)?;
        write_new(
            &a.out.join(format!("{}.key", s.name)),
            &key.serialize_pem(),
            true,
        )?;
        write_new(
            &a.out.join(format!("{}.password", s.name)),
            &format!("{pw}\n"),
            true,
        )?;
        dictionary.push_str(&format!("{}:{pw}\n", s.name));
    }
    write_new(&a.out.join("passwords"), &dictionary, true)?;

    let d = a.out.display();
    println!(
        "made in {d}: ca.pem, ca.key (keep it off the stations), and per station NAME.pem, NAME.key, NAME.password; passwords (the dictionary)"
    );
    for s in &stations {
        println!(
            "\n# station {n}:\n[tls]\nroot_ca = \"{d}/ca.pem\"\ncert = \"{d}/{n}.pem\"\nkey = \"{d}/{n}.key\"\n[auth]\nuser = \"{n}\"\npassword_file = \"{d}/{n}.password\"\ndictionary_file = \"{d}/passwords\"",
            n = s.name
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_dates() {
        assert_eq!(civil(0), (1970, 1, 1));
        assert_eq!(civil(59), (1970, 3, 1));
        assert_eq!(civil(11_016), (2000, 2, 29));
        assert_eq!(civil(20_805), (2026, 12, 18));
    }

    #[test]
    fn stations_parse() {
        let s = parse_station("a=10.0.0.1,lab-a.example").unwrap();
        assert_eq!((s.name.as_str(), s.hosts.len()), ("a", 2));
        assert!(parse_station("a/b").is_err());
        assert!(parse_station("a=").is_err());
    }
}
