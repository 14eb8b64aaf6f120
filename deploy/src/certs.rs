//! `hri certs`: a certificate authority and one certificate per host for Zenoh's mutual TLS.
//! The common name of a host certificate is the identity Zenoh's `access_control` matches
//! (`cert_common_names`), so name hosts by role: `robot-pc`, `gpu-host`.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use rcgen::{
    BasicConstraints, CertificateParams, DistinguishedName, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};

/// Options of `hri certs`.
#[derive(Debug, clap::Args)]
pub struct CertsArgs {
    /// Folder for `ca.pem`, `ca-key.pem` and `<name>.pem` / `<name>-key.pem` per host. An
    /// existing CA there is reused, so hosts can be added later.
    #[arg(long, default_value = "certs")]
    pub out: PathBuf,
    /// A host: `NAME[=SAN,SAN...]`. NAME is the certificate's common name (the identity in
    /// access_control); SANs are the DNS names or IP addresses peers connect to it by
    /// (default: NAME, localhost, 127.0.0.1). Repeat for each host.
    #[arg(long = "host", required = true)]
    pub hosts: Vec<String>,
    /// Common name of a new CA.
    #[arg(long, default_value = "hri CA")]
    pub ca_name: String,
}

/// One host to certify.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HostSpec {
    pub name: String,
    pub sans: Vec<String>,
}

impl HostSpec {
    /// Parses `NAME[=SAN,SAN...]`.
    pub fn parse(s: &str) -> Result<Self> {
        let (name, sans) = match s.split_once('=') {
            Some((n, rest)) => (n.trim(), rest.split(',').map(|x| x.trim().to_owned()).filter(|x| !x.is_empty()).collect()),
            None => (s.trim(), Vec::new()),
        };
        if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c)) {
            bail!("host name {name:?}: use letters, digits, '-', '_' or '.'");
        }
        let sans = if sans.is_empty() { vec![name.to_owned(), "localhost".into(), "127.0.0.1".into()] } else { sans };
        Ok(Self { name: name.to_owned(), sans })
    }
}

fn ca_params(name: &str) -> CertificateParams {
    let mut p = CertificateParams::default();
    let mut dn = DistinguishedName::new();
    dn.push(DnType::CommonName, name);
    p.distinguished_name = dn;
    p.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    p.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign, KeyUsagePurpose::DigitalSignature];
    p
}

fn write_file(path: &Path, text: &str, private: bool) -> Result<()> {
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    #[cfg(unix)]
    if private {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600))
            .with_context(|| format!("restricting {}", path.display()))?;
    }
    Ok(())
}

/// Makes (or reuses) the CA in `out` and a certificate signed by it for each host; returns
/// the files written.
pub fn generate(out: &Path, ca_name: &str, hosts: &[HostSpec]) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let (ca_pem, ca_key_pem, name_file) = (out.join("ca.pem"), out.join("ca-key.pem"), out.join("ca-name.txt"));
    let mut written = Vec::new();
    let ca_key = if ca_pem.exists() && ca_key_pem.exists() {
        let name = std::fs::read_to_string(&name_file)
            .with_context(|| format!("reading {} (the CA's common name, written with the CA)", name_file.display()))?;
        if name.trim() != ca_name {
            bail!("{} holds CA {:?}, not {ca_name:?}; pass --ca-name {:?} or another --out", out.display(), name.trim(), name.trim());
        }
        let pem = std::fs::read_to_string(&ca_key_pem).with_context(|| format!("reading {}", ca_key_pem.display()))?;
        KeyPair::from_pem(&pem).with_context(|| format!("parsing {}", ca_key_pem.display()))?
    } else {
        let key = KeyPair::generate().context("generating the CA key")?;
        let cert = ca_params(ca_name).self_signed(&key).context("self-signing the CA")?;
        write_file(&ca_pem, &cert.pem(), false)?;
        write_file(&ca_key_pem, &key.serialize_pem(), true)?;
        write_file(&name_file, ca_name, false)?;
        written.extend([ca_pem.clone(), ca_key_pem.clone()]);
        key
    };
    // The issuer needs only the CA's subject and key: rebuilt from its name, it signs exactly
    // as the CA that was written.
    let issuer = Issuer::new(ca_params(ca_name), ca_key);
    for h in hosts {
        let mut p = CertificateParams::new(h.sans.clone()).with_context(|| format!("SANs of {}", h.name))?;
        let mut dn = DistinguishedName::new();
        dn.push(DnType::CommonName, h.name.as_str());
        p.distinguished_name = dn;
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature, KeyUsagePurpose::KeyEncipherment];
        // Every host both listens (server) and connects (client) in Zenoh.
        p.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
        let key = KeyPair::generate().with_context(|| format!("generating the key of {}", h.name))?;
        let cert = p.signed_by(&key, &issuer).with_context(|| format!("signing the certificate of {}", h.name))?;
        let (c, k) = (out.join(format!("{}.pem", h.name)), out.join(format!("{}-key.pem", h.name)));
        write_file(&c, &cert.pem(), false)?;
        write_file(&k, &key.serialize_pem(), true)?;
        written.extend([c, k]);
    }
    Ok(written)
}

/// `hri certs`.
pub fn run(args: &CertsArgs) -> Result<()> {
    let hosts = args.hosts.iter().map(|h| HostSpec::parse(h)).collect::<Result<Vec<_>>>()?;
    for p in generate(&args.out, &args.ca_name, &hosts)? {
        println!("{}", p.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn host_specs_parse_with_default_and_given_sans() {
        let h = HostSpec::parse("robot-pc").expect("plain");
        assert_eq!(h.sans, ["robot-pc", "localhost", "127.0.0.1"]);
        let h = HostSpec::parse("gpu-host=10.0.0.2, gpu.lab").expect("sans");
        assert_eq!((h.name.as_str(), h.sans.clone()), ("gpu-host", vec!["10.0.0.2".to_owned(), "gpu.lab".into()]));
        assert!(HostSpec::parse("=x").is_err());
        assert!(HostSpec::parse("a b").is_err());
    }

    #[test]
    fn a_second_run_reuses_the_ca_and_a_wrong_ca_name_is_refused() {
        let dir = tempfile::tempdir().expect("dir");
        let first = generate(dir.path(), "hri CA", &[HostSpec::parse("robot-pc").expect("h")]).expect("first");
        assert_eq!(first.len(), 4);
        let ca = std::fs::read_to_string(dir.path().join("ca.pem")).expect("ca");
        let second = generate(dir.path(), "hri CA", &[HostSpec::parse("gpu-host").expect("h")]).expect("second");
        assert_eq!(second.len(), 2, "CA reused: {second:?}");
        assert_eq!(std::fs::read_to_string(dir.path().join("ca.pem")).expect("ca"), ca);
        assert!(generate(dir.path(), "other CA", &[]).is_err());
    }
}
