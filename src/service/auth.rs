//! Bearer tokens and who may do what.
//!
//! A token is `slurry_<id>_<secret>`: `id` (16 hex digits) names its row, `secret` (64 hex
//! digits, 256 random bits) proves it. The database keeps only HMAC-SHA-256(key, secret)
//! (RFC 2104), under a 256-bit key of the data dir's own (`auth.key`, mode 0600), and compares
//! MACs in constant time; a stolen database alone authenticates nobody. Tokens carry one
//! [`Scope`]; their `name` is the principal that owns the jobs and sweeps they create.
//!
//! The same key signs artifact links (`?access=`), which let a viewer that cannot send an
//! `Authorization` header (a hosted Lichtblick or Foxglove opening a job's recording) read one
//! job's artifacts until the link expires.

use std::io::Write;
use std::path::Path;

use hmac::{Hmac, KeyInit, Mac};
use sha2::Sha256;
use thiserror::Error;

#[cfg(test)]
use crate::service::db::SqliteStore;
use crate::service::db::{DbError, JobStore, TokenRow};

type HmacSha256 = Hmac<Sha256>;

/// What a token may do; each scope includes the ones before it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Scope {
    /// Read its own jobs and sweeps, validate scenarios.
    Read,
    /// And submit, sweep and cancel its own jobs (default).
    Submit,
    /// And see, cancel and delete everyone's; no quota applies.
    Admin,
}

impl Scope {
    /// Every scope, as the command line names them.
    pub const NAMES: [&'static str; 3] = ["read", "submit", "admin"];

    /// The wire name.
    pub fn name(self) -> &'static str {
        match self {
            Scope::Read => "read",
            Scope::Submit => "submit",
            Scope::Admin => "admin",
        }
    }

    /// Parses a wire name.
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "read" => Scope::Read,
            "submit" => Scope::Submit,
            "admin" => Scope::Admin,
            _ => return None,
        })
    }
}

/// Who is asking: a token's principal, or the one principal of a service run without
/// authentication.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Principal {
    /// The owner name of what it creates.
    pub name: String,
    /// What it may do.
    pub scope: Scope,
    /// A signed artifact link reads this one job only.
    pub only_job: Option<String>,
}

impl Principal {
    /// The principal of a service run with `--no-auth`: an admin named `local`.
    pub fn local() -> Self {
        Principal { name: "local".into(), scope: Scope::Admin, only_job: None }
    }

    /// Whether it may see a job or sweep owned by `owner` with id `id`.
    pub fn sees(&self, owner: &str, id: &str) -> bool {
        if let Some(only) = &self.only_job {
            return only == id;
        }
        self.scope == Scope::Admin || self.name == owner
    }

    /// The owner filter of its job listings (`None`: everyone's).
    pub fn owner_filter(&self) -> Option<&str> {
        (self.scope != Scope::Admin).then_some(self.name.as_str())
    }
}

/// Why a token or a key could not be made or checked.
#[derive(Debug, Error)]
pub enum AuthError {
    /// The key file could not be read or made.
    #[error("{0}: {1}")]
    Key(std::path::PathBuf, std::io::Error),
    /// The key file is not 32 bytes.
    #[error("{0}: not a 32-byte key; remove it to make a new one (every token is then invalid)")]
    BadKey(std::path::PathBuf),
    /// The system's random source failed.
    #[error("random source: {0}")]
    Random(String),
    /// The database failed.
    #[error(transparent)]
    Db(#[from] DbError),
    /// A token name that is empty, too long, or not of letters, digits, `-`, `_`, `.`, `@`.
    #[error("token name {0:?}: 1 to 64 characters of letters, digits, '-', '_', '.', '@'")]
    BadName(String),
}

/// The service's MAC key, read from `DIR/auth.key` or made there on first use.
#[derive(Clone)]
pub struct Keyring {
    key: [u8; 32],
}

impl std::fmt::Debug for Keyring {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Keyring(..)")
    }
}

fn random<const N: usize>() -> Result<[u8; N], AuthError> {
    let mut b = [0u8; N];
    getrandom::fill(&mut b).map_err(|e| AuthError::Random(e.to_string()))?;
    Ok(b)
}

/// Lower-case hex of `bytes`.
pub(crate) fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

impl Keyring {
    /// The key of a service whose state is in `db`: kept in the database if several
    /// machines share it (the first process to start makes it), else in data dir `dir`.
    pub fn for_store(db: &dyn JobStore, dir: &Path) -> Result<Self, AuthError> {
        if !db.is_shared() {
            return Self::open(dir);
        }
        let key = db.shared_key(&random::<32>()?)?;
        let key: [u8; 32] =
            key.try_into().map_err(|_| AuthError::BadKey(dir.join("(database)")))?;
        Ok(Keyring { key })
    }

    /// Opens the key of data dir `dir`, making it (mode 0600) if there is none.
    pub fn open(dir: &Path) -> Result<Self, AuthError> {
        let path = dir.join("auth.key");
        let key_err = |e| AuthError::Key(path.clone(), e);
        std::fs::create_dir_all(dir).map_err(|e| AuthError::Key(dir.to_path_buf(), e))?;
        match std::fs::read(&path) {
            Ok(bytes) => {
                let key: [u8; 32] =
                    bytes.try_into().map_err(|_| AuthError::BadKey(path.clone()))?;
                Ok(Keyring { key })
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                let key = random::<32>()?;
                let mut o = std::fs::OpenOptions::new();
                o.write(true).create_new(true);
                #[cfg(unix)]
                std::os::unix::fs::OpenOptionsExt::mode(&mut o, 0o600);
                match o.open(&path) {
                    Ok(mut f) => {
                        f.write_all(&key).map_err(key_err)?;
                        f.sync_all().map_err(key_err)?;
                        Ok(Keyring { key })
                    }
                    // Made by a concurrent process meanwhile: use that one.
                    Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Self::open(dir),
                    Err(e) => Err(key_err(e)),
                }
            }
            Err(e) => Err(key_err(e)),
        }
    }

    fn mac(&self, msg: &[u8]) -> HmacSha256 {
        // HMAC takes a key of any length: this cannot fail.
        let mut m = <HmacSha256 as KeyInit>::new_from_slice(&self.key)
            .unwrap_or_else(|_| unreachable!("HMAC accepts any key length"));
        m.update(msg);
        m
    }

    /// Makes a token for principal `name` with `scope`, stores its MAC, and returns the token
    /// (shown once; it cannot be recovered) and its id.
    pub fn create_token(
        &self,
        db: &dyn JobStore,
        name: &str,
        scope: Scope,
        now: &str,
    ) -> Result<(String, String), AuthError> {
        let ok = (1..=64).contains(&name.len())
            && name.chars().all(|c| c.is_ascii_alphanumeric() || "-_.@".contains(c));
        if !ok {
            return Err(AuthError::BadName(name.into()));
        }
        let id = hex(&random::<8>()?);
        let secret = hex(&random::<32>()?);
        let mac = self.mac(secret.as_bytes()).finalize().into_bytes().to_vec();
        db.insert_token(&TokenRow {
            id: id.clone(),
            name: name.into(),
            scope: scope.name().into(),
            mac,
            created: now.into(),
            revoked: false,
        })?;
        Ok((format!("slurry_{id}_{secret}"), id))
    }

    /// The principal `token` authenticates, if any (unknown, malformed, revoked and wrong
    /// tokens alike give `None`).
    pub fn verify(&self, db: &dyn JobStore, token: &str) -> Result<Option<Principal>, AuthError> {
        let Some((id, secret)) = token.strip_prefix("slurry_").and_then(|t| t.split_once('_'))
        else {
            return Ok(None);
        };
        if id.len() != 16 || !id.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Ok(None);
        }
        let Some(row) = db.token(id)? else {
            return Ok(None);
        };
        if row.revoked || self.mac(secret.as_bytes()).verify_slice(&row.mac).is_err() {
            return Ok(None);
        }
        Ok(Scope::parse(&row.scope).map(|scope| Principal {
            name: row.name,
            scope,
            only_job: None,
        }))
    }

    /// A signature letting its bearer read job `id`'s artifacts until `expires` (Unix
    /// seconds): `EXPIRES.MAC` in hex.
    pub fn sign_link(&self, id: &str, expires: u64) -> String {
        let tag = self.mac(format!("artifacts:{id}:{expires}").as_bytes()).finalize().into_bytes();
        format!("{expires}.{}", hex(&tag))
    }

    /// Whether `access` is a valid, unexpired [`Keyring::sign_link`] of job `id` at `now`
    /// (Unix seconds).
    pub fn check_link(&self, id: &str, access: &str, now: u64) -> bool {
        let Some((exp, tag)) = access.split_once('.') else {
            return false;
        };
        let Ok(expires) = exp.parse::<u64>() else {
            return false;
        };
        if expires < now || tag.len() != 64 {
            return false;
        }
        let bytes: Option<Vec<u8>> = (0..32)
            .map(|i| tag.get(2 * i..2 * i + 2).and_then(|h| u8::from_str_radix(h, 16).ok()))
            .collect();
        let Some(bytes) = bytes else {
            return false;
        };
        self.mac(format!("artifacts:{id}:{expires}").as_bytes()).verify_slice(&bytes).is_ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn store(tag: &str) -> (std::path::PathBuf, SqliteStore, Keyring) {
        let dir = std::env::temp_dir().join(format!("slurry-auth-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("dir");
        let db = SqliteStore::open(&dir.join("jobs.sqlite")).expect("db");
        let keys = Keyring::open(&dir).expect("key");
        (dir, db, keys)
    }

    #[test]
    fn a_token_authenticates_its_principal_and_nothing_else_does() {
        let (dir, db, keys) = store("tokens");
        let (token, id) = keys.create_token(&db, "ann", Scope::Submit, "t").expect("token");
        let p = keys.verify(&db, &token).expect("verify").expect("valid");
        assert_eq!((p.name.as_str(), p.scope), ("ann", Scope::Submit));
        // Only the MAC is stored.
        let row = db.token(&id).expect("row").expect("stored");
        assert!(!token.contains(&hex(&row.mac)) && row.mac.len() == 32);
        // One changed character of the secret, another id, garbage: nobody.
        let mut wrong = token.clone();
        let last = wrong.pop().expect("char");
        wrong.push(if last == '0' { '1' } else { '0' });
        for t in [wrong.as_str(), "slurry_0000000000000000_00", "Bearer x", "", "slurry_"] {
            assert_eq!(keys.verify(&db, t).expect("verify"), None, "{t}");
        }
        // The same key from disk verifies; a revoked token does not.
        let again = Keyring::open(&dir).expect("reopen");
        assert!(again.verify(&db, &token).expect("verify").is_some());
        assert!(db.revoke_token(&id).expect("revoke"));
        assert_eq!(keys.verify(&db, &token).expect("verify"), None);
        assert!(keys.create_token(&db, "a b", Scope::Read, "t").is_err());
        std::fs::remove_dir_all(&dir).expect("clean");
    }

    #[test]
    fn a_signed_link_reads_one_job_until_it_expires() {
        let (dir, _db, keys) = store("links");
        let sig = keys.sign_link("job-1", 1000);
        assert!(keys.check_link("job-1", &sig, 999));
        assert!(keys.check_link("job-1", &sig, 1000));
        assert!(!keys.check_link("job-1", &sig, 1001), "expired");
        assert!(!keys.check_link("job-2", &sig, 10), "another job");
        let forged = sig.replacen("1000", "9000", 1);
        assert!(!keys.check_link("job-1", &forged, 10), "a later expiry is not signed");
        assert!(!keys.check_link("job-1", "1000.zz", 10));
        std::fs::remove_dir_all(&dir).expect("clean");
    }

    #[test]
    fn scopes_include_the_ones_before_and_principals_see_their_own() {
        assert!(Scope::Admin > Scope::Submit && Scope::Submit > Scope::Read);
        for n in Scope::NAMES {
            assert_eq!(Scope::parse(n).map(Scope::name), Some(n));
        }
        let ann = Principal { name: "ann".into(), scope: Scope::Submit, only_job: None };
        assert!(ann.sees("ann", "j") && !ann.sees("bob", "j"));
        assert_eq!(ann.owner_filter(), Some("ann"));
        assert!(Principal::local().sees("bob", "j"));
        let link = Principal { only_job: Some("j".into()), ..ann };
        assert!(link.sees("bob", "j") && !link.sees("ann", "k"));
    }
}
