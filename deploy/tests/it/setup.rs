//! A second `scripts/setup.sh` run downloads nothing: with apt-get, sudo, curl and wget
//! replaced by failing stand-ins and pip's package index unreachable, it still succeeds and
//! logs no install step. (`scripts/test.sh` runs setup.sh first, so here it is a second run.)

use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::Command;

#[test]
fn a_second_setup_run_downloads_nothing() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let shims = tempfile::tempdir().expect("dir");
    for tool in ["apt-get", "apt", "sudo", "curl", "wget"] {
        let p = shims.path().join(tool);
        std::fs::write(&p, "#!/bin/sh\necho \"DOWNLOAD ATTEMPT: $0 $*\" >&2\nexit 97\n").expect("write");
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    }
    let path = format!("{}:{}", shims.path().display(), std::env::var("PATH").unwrap_or_default());
    let out = Command::new("bash")
        .arg(repo.join("scripts/setup.sh"))
        .env("PATH", path)
        .env("PIP_NO_INDEX", "1")
        .env("PIP_INDEX_URL", "http://127.0.0.1:9/simple")
        .output()
        .expect("bash scripts/setup.sh");
    let log = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "setup.sh failed offline on a set-up machine:\n{log}");
    for step in ["DOWNLOAD ATTEMPT", "apt: installing", "pip: ", "creating .venv"] {
        assert!(!log.contains(step), "a second setup.sh run did {step:?}:\n{log}");
    }
    assert!(log.contains("environment ready"), "{log}");
}
