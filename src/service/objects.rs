//! Job files in an S3-compatible object store (`--artifacts s3://BUCKET/PREFIX`), through the
//! `object_store` crate. A worker runs a job in a local scratch directory, as on one machine;
//! what another machine needs is copied to the store under `PREFIX/JOB_ID/`:
//!
//! - `run.mcap` and `summary.json`, uploaded when the job ends (the recording in parts of
//!   [`PART_BYTES`], so no file is held in memory), before its end is stored: a job the
//!   database calls ended has its files in the store;
//! - while it runs, at each checkpoint, `attempts/ATTEMPT/part-OFFSET` (the bytes the partial
//!   recording grew by since the last checkpoint, so each byte is sent once) and then
//!   `attempts/ATTEMPT/run.checkpoint`. `ATTEMPT` is a time-ordered id per claim: a job
//!   resumed on another machine takes the newest attempt's checkpoint and the parts before it,
//!   and a worker that lost its lease writes only under its own, older attempt.
//!
//! Any API process serves the files from the store with the same Range, ETag and CORS
//! behaviour as files on disk (`routes`). Endpoint, region and credentials come from the
//! usual `AWS_*` environment variables (`AWS_ENDPOINT_URL`, `AWS_REGION`,
//! `AWS_ACCESS_KEY_ID`, `AWS_SECRET_ACCESS_KEY`, `AWS_SESSION_TOKEN`, …); an `http://`
//! endpoint is allowed because it was named.
//!
//! The store's requests run on a runtime of their own (one thread), so the blocking calls of
//! worker threads and the async calls of the API take the same client.

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use bytes::Bytes;
use futures_util::stream::BoxStream;
use futures_util::{StreamExt, TryStreamExt};
use object_store::path::Path as Key;
use object_store::{GetOptions, GetRange, ObjectMeta, ObjectStore, ObjectStoreExt, PutPayload};
use thiserror::Error;

/// Size of the parts a recording is uploaded in [bytes] (8 MiB; S3 wants at least 5 MiB).
pub const PART_BYTES: usize = 8 << 20;

/// Why the object store failed.
#[derive(Debug, Error)]
pub enum ObjectsError {
    /// The `--artifacts` URL or the environment does not make a store.
    #[error("--artifacts {url}: {reason}")]
    Config {
        /// The URL given.
        url: String,
        /// What is wrong.
        reason: String,
    },
    /// A request to the store failed.
    #[error("object store {url}, {key}: {source}")]
    Store {
        /// The store's URL.
        url: String,
        /// The object.
        key: String,
        /// The store's error.
        source: Box<object_store::Error>,
    },
    /// A local file could not be read or written.
    #[error("{0}: {1}")]
    Io(PathBuf, std::io::Error),
    /// The store's runtime could not start.
    #[error("object store runtime: {0}")]
    Runtime(std::io::Error),
}

/// An S3-compatible bucket (and a prefix in it) holding every job's files.
pub struct Objects {
    store: Arc<dyn ObjectStore>,
    /// `PREFIX` without slashes at either end ("" for the bucket's root).
    prefix: String,
    url: String,
    /// Runs the store's requests; `None` only while dropping.
    rt: Option<tokio::runtime::Runtime>,
}

impl std::fmt::Debug for Objects {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Objects({})", self.url)
    }
}

impl Drop for Objects {
    fn drop(&mut self) {
        // A runtime may not be dropped on an async thread (the API's, in tests): let go of it
        // without waiting.
        if let Some(rt) = self.rt.take() {
            rt.shutdown_background();
        }
    }
}

/// Splits `s3://BUCKET/PREFIX` into the bucket and the prefix (without slashes at its ends).
pub fn parse_url(url: &str) -> Result<(String, String), String> {
    let rest = url.strip_prefix("s3://").ok_or("the URL is s3://BUCKET[/PREFIX]")?;
    let (bucket, prefix) = rest.split_once('/').unwrap_or((rest, ""));
    let valid = |c: char| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-' || c == '.';
    if bucket.len() < 3 || bucket.len() > 63 || !bucket.chars().all(valid) {
        return Err(format!(
            "the bucket {bucket:?} is not an S3 bucket name (3 to 63 of a-z, 0-9, '-', '.')"
        ));
    }
    let prefix = prefix.trim_matches('/');
    if prefix.split('/').any(|s| s == "." || s == "..") || prefix.contains("//") {
        return Err(format!("the prefix {prefix:?} has an empty, '.' or '..' part"));
    }
    Ok((bucket.to_string(), prefix.to_string()))
}

impl Objects {
    /// Opens the store at `url` (`s3://BUCKET[/PREFIX]`) with the settings of the `AWS_*`
    /// environment. Nothing is sent until the first request.
    pub fn open(url: &str) -> Result<Self, ObjectsError> {
        let config = |reason: String| ObjectsError::Config { url: url.into(), reason };
        let (bucket, prefix) = parse_url(url).map_err(config)?;
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("slurry-objects")
            .enable_all()
            .build()
            .map_err(ObjectsError::Runtime)?;
        let endpoint = ["AWS_ENDPOINT_URL_S3", "AWS_ENDPOINT_URL", "AWS_ENDPOINT"]
            .iter()
            .find_map(|k| std::env::var(k).ok());
        let mut b = object_store::aws::AmazonS3Builder::from_env()
            .with_bucket_name(&bucket)
            .with_http_connector(object_store::client::SpawnedReqwestConnector::new(
                rt.handle().clone(),
            ));
        if endpoint.as_deref().is_some_and(|e| e.starts_with("http://")) {
            b = b.with_allow_http(true);
        }
        let store = b.build().map_err(|e| config(e.to_string()))?;
        Ok(Objects { store: Arc::new(store), prefix, url: url.into(), rt: Some(rt) })
    }

    /// The URL it was opened with.
    pub fn url(&self) -> &str {
        &self.url
    }

    fn key(&self, parts: &[&str]) -> Key {
        let mut s = self.prefix.clone();
        for p in parts {
            if !s.is_empty() {
                s.push('/');
            }
            s.push_str(p);
        }
        Key::from(s)
    }

    /// The key of job `id`'s file `name` (`run.mcap`, `summary.json`).
    fn file_key(&self, id: &str, name: &str) -> Key {
        self.key(&[id, name])
    }

    fn err(&self, key: &Key) -> impl Fn(object_store::Error) -> ObjectsError + '_ {
        let key = key.to_string();
        move |e| ObjectsError::Store {
            url: self.url.clone(),
            key: key.clone(),
            source: Box::new(e),
        }
    }

    /// Runs `f` on the store's runtime and waits (worker and blocking threads only).
    fn block<T>(&self, f: impl std::future::Future<Output = T>) -> T {
        match &self.rt {
            Some(rt) => rt.block_on(f),
            None => unreachable!("the runtime is taken only by drop"),
        }
    }

    /// Uploads the local file `path` as job `id`'s `name`, in parts of [`PART_BYTES`].
    /// Returns its size [bytes].
    pub fn upload(&self, id: &str, name: &str, path: &Path) -> Result<u64, ObjectsError> {
        let key = self.file_key(id, name);
        self.upload_file(&key, path)
    }

    fn upload_file(&self, key: &Key, path: &Path) -> Result<u64, ObjectsError> {
        let io = |e| ObjectsError::Io(path.to_path_buf(), e);
        let mut file = std::fs::File::open(path).map_err(io)?;
        self.block(async {
            let mut w = object_store::buffered::BufWriter::with_capacity(
                Arc::clone(&self.store),
                key.clone(),
                PART_BYTES,
            );
            let mut total = 0u64;
            loop {
                let mut chunk = vec![0u8; PART_BYTES];
                let n = read_full(&mut file, &mut chunk).map_err(io)?;
                if n == 0 {
                    break;
                }
                chunk.truncate(n);
                total += n as u64;
                w.put(Bytes::from(chunk)).await.map_err(self.err(key))?;
            }
            std::future::poll_fn(|cx| {
                tokio::io::AsyncWrite::poll_shutdown(std::pin::Pin::new(&mut w), cx)
            })
            .await
            .map_err(|e| ObjectsError::Store {
                url: self.url.clone(),
                key: key.to_string(),
                source: Box::new(object_store::Error::Generic { store: "S3", source: Box::new(e) }),
            })?;
            Ok(total)
        })
    }

    fn put(&self, key: &Key, bytes: Vec<u8>) -> Result<(), ObjectsError> {
        self.block(self.store.put(key, PutPayload::from(bytes))).map(|_| ()).map_err(self.err(key))
    }

    /// Objects under `parts` (recursively), in key order.
    fn list(&self, parts: &[&str]) -> Result<Vec<ObjectMeta>, ObjectsError> {
        let key = self.key(parts);
        let mut all: Vec<ObjectMeta> =
            self.block(self.store.list(Some(&key)).try_collect()).map_err(self.err(&key))?;
        all.sort_by(|a, b| a.location.cmp(&b.location));
        Ok(all)
    }

    /// Copies the object `key` into the local file `path`.
    fn download(&self, key: &Key, path: &Path) -> Result<u64, ObjectsError> {
        let io = |e| ObjectsError::Io(path.to_path_buf(), e);
        let mut file = std::fs::File::create(path).map_err(io)?;
        let n = self.append_to(key, &mut file).map_err(|e| match e {
            Appended::Io(e) => io(e),
            Appended::Store(e) => e,
        })?;
        file.sync_all().map_err(io)?;
        Ok(n)
    }

    fn append_to(&self, key: &Key, file: &mut std::fs::File) -> Result<u64, Appended> {
        self.block(async {
            let got = self.store.get(key).await.map_err(|e| Appended::Store(self.err(key)(e)))?;
            let mut s = got.into_stream();
            let mut n = 0u64;
            while let Some(b) = s.next().await {
                let b = b.map_err(|e| Appended::Store(self.err(key)(e)))?;
                file.write_all(&b).map_err(Appended::Io)?;
                n += b.len() as u64;
            }
            Ok(n)
        })
    }

    /// Deletes every object under `parts`; returns their summed size [bytes].
    fn delete_under(&self, parts: &[&str]) -> Result<u64, ObjectsError> {
        let all = self.list(parts)?;
        let mut bytes = 0;
        for m in &all {
            match self.block(self.store.delete(&m.location)) {
                Ok(()) | Err(object_store::Error::NotFound { .. }) => bytes += m.size,
                Err(e) => return Err(self.err(&m.location)(e)),
            }
        }
        Ok(bytes)
    }

    /// Deletes job `id`'s files; returns their size [bytes].
    pub fn remove_job(&self, id: &str) -> Result<u64, ObjectsError> {
        self.delete_under(&[id])
    }

    /// The size of every job's files [bytes].
    pub fn total_bytes(&self) -> Result<u64, ObjectsError> {
        Ok(self.list(&[])?.iter().map(|m| m.size).sum())
    }

    /// Deletes the checkpoints and recording parts of job `id`'s attempts up to `upto`
    /// (that attempt and the ones before it; `None`: all), once the job has ended.
    pub fn forget_attempts(&self, id: &str, upto: Option<&str>) -> Result<(), ObjectsError> {
        self.delete_attempts(id, |a| upto.is_none_or(|u| a <= u))
    }

    /// Deletes the objects of job `id`'s attempts whose name `doomed` picks.
    fn delete_attempts(&self, id: &str, doomed: impl Fn(&str) -> bool) -> Result<(), ObjectsError> {
        let base = self.key(&[id, "attempts"]);
        for m in self.list(&[id, "attempts"])? {
            let attempt = m.location.prefix_match(&base).and_then(|mut p| p.next());
            if attempt.is_some_and(|a| doomed(a.as_ref())) {
                match self.block(self.store.delete(&m.location)) {
                    Ok(()) | Err(object_store::Error::NotFound { .. }) => {}
                    Err(e) => return Err(self.err(&m.location)(e)),
                }
            }
        }
        Ok(())
    }

    /// Copies job `id`'s newest attempt that has a checkpoint into `dir`: `run.checkpoint`
    /// and `run.mcap.partial` (its parts joined, up to the first missing one). Returns the
    /// attempt, or `None` if no attempt has a checkpoint (the job starts over). With
    /// `partial_only`, the newest attempt with parts is taken (to repair what it recorded).
    pub fn restore(
        &self,
        id: &str,
        dir: &Path,
        partial_only: bool,
    ) -> Result<Option<String>, ObjectsError> {
        let mut attempts: BTreeMap<String, (Option<Key>, Vec<(u64, Key)>)> = BTreeMap::new();
        let base = self.key(&[id, "attempts"]);
        for m in self.list(&[id, "attempts"])? {
            let Some(rest) = m.location.prefix_match(&base) else { continue };
            let parts: Vec<_> = rest.map(|p| p.as_ref().to_string()).collect();
            let [attempt, name] = parts.as_slice() else { continue };
            let entry = attempts.entry(attempt.clone()).or_default();
            if name == "run.checkpoint" {
                entry.0 = Some(m.location.clone());
            } else if let Some(off) =
                name.strip_prefix("part-").and_then(|h| u64::from_str_radix(h, 16).ok())
            {
                entry.1.push((off, m.location.clone()));
            }
        }
        let chosen = attempts
            .into_iter()
            .rev()
            .find(|(_, (ck, parts))| if partial_only { !parts.is_empty() } else { ck.is_some() });
        let Some((attempt, (ck, mut parts))) = chosen else { return Ok(None) };
        if let (Some(ck), false) = (&ck, partial_only) {
            self.download(ck, &dir.join("run.checkpoint"))?;
        }
        parts.sort();
        let path = dir.join("run.mcap.partial");
        let io = |e| ObjectsError::Io(path.clone(), e);
        let mut file = std::fs::File::create(&path).map_err(io)?;
        let mut at = 0u64;
        for (off, key) in parts {
            if off != at {
                break;
            }
            at += self.append_to(&key, &mut file).map_err(|e| match e {
                Appended::Io(e) => io(e),
                Appended::Store(e) => e,
            })?;
        }
        file.sync_all().map_err(io)?;
        Ok(Some(attempt))
    }

    /// Job `id`'s file `name`, if it is in the store.
    pub async fn head(&self, id: &str, name: &str) -> Result<Option<ObjectMeta>, ObjectsError> {
        let key = self.file_key(id, name);
        match self.store.head(&key).await {
            Ok(m) => Ok(Some(m)),
            Err(object_store::Error::NotFound { .. }) => Ok(None),
            Err(e) => Err(self.err(&key)(e)),
        }
    }

    /// The bytes `range` of job `id`'s file `name` (all of it with `None`), as a stream.
    pub async fn read(
        &self,
        id: &str,
        name: &str,
        range: Option<Range<u64>>,
    ) -> Result<BoxStream<'static, Result<Bytes, std::io::Error>>, ObjectsError> {
        let key = self.file_key(id, name);
        let opts = GetOptions { range: range.map(GetRange::Bounded), ..GetOptions::default() };
        let got = self.store.get_opts(&key, opts).await.map_err(self.err(&key))?;
        Ok(got.into_stream().map_err(std::io::Error::other).boxed())
    }

    /// The uploader of one attempt of job `id` (see [`Attempt::checkpointed`]).
    pub fn attempt(self: &Arc<Self>, id: &str, restored: Option<String>) -> Attempt {
        let name = uuid::Uuid::now_v7().simple().to_string();
        Attempt { objects: Arc::clone(self), id: id.into(), name, sent: 0, stale: restored }
    }
}

enum Appended {
    Io(std::io::Error),
    Store(ObjectsError),
}

/// Reads until `buf` is full or the file ends; returns the bytes read.
fn read_full(file: &mut std::fs::File, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match file.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// One claim's copies of a running job's checkpoint and recording in the store.
pub struct Attempt {
    objects: Arc<Objects>,
    id: String,
    /// This attempt's time-ordered id.
    name: String,
    /// Bytes of the partial recording already sent.
    sent: u64,
    /// Earlier attempts' objects, deleted once this one has a checkpoint stored.
    stale: Option<String>,
}

impl Attempt {
    /// After a checkpoint was written to `dir/run.checkpoint`, with the partial recording
    /// `dir/run.mcap.partial` final up to `recorded` bytes: sends those bytes not sent yet as
    /// one part (not a byte past `recorded`: the MCAP writer patches an open chunk's header in
    /// place when it closes it), then the checkpoint, so a stored checkpoint always has its
    /// recording before it. Then, the first time, deletes the attempts before this one.
    pub fn checkpointed(&mut self, dir: &Path, recorded: Option<u64>) -> Result<(), ObjectsError> {
        let ck_path = dir.join("run.checkpoint");
        let ck = std::fs::read(&ck_path).map_err(|e| ObjectsError::Io(ck_path.clone(), e))?;
        let partial = dir.join("run.mcap.partial");
        let io = |e| ObjectsError::Io(partial.clone(), e);
        if let (Some(len), Ok(mut f)) = (recorded, std::fs::File::open(&partial)) {
            if len > self.sent {
                std::io::Seek::seek(&mut f, std::io::SeekFrom::Start(self.sent)).map_err(io)?;
                let mut grown = Vec::new();
                f.take(len - self.sent).read_to_end(&mut grown).map_err(io)?;
                let part = format!("part-{:016x}", self.sent);
                let key = self.objects.key(&[&self.id, "attempts", &self.name, &part]);
                self.objects.put(&key, grown)?;
                self.sent = len;
            }
        }
        let key = self.objects.key(&[&self.id, "attempts", &self.name, "run.checkpoint"]);
        self.objects.put(&key, ck)?;
        if self.stale.is_some() {
            let name = self.name.as_str();
            self.objects.delete_attempts(&self.id, |a| a < name)?;
            self.stale = None;
        }
        Ok(())
    }

    /// This attempt's time-ordered name.
    pub fn name(&self) -> &str {
        &self.name
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_name_a_bucket_and_a_clean_prefix() {
        assert_eq!(parse_url("s3://jobs"), Ok(("jobs".into(), String::new())));
        assert_eq!(parse_url("s3://my.jobs/lab/a/"), Ok(("my.jobs".into(), "lab/a".into())));
        assert!(parse_url("file:///x").is_err());
        assert!(parse_url("s3://J").is_err(), "too short and upper case");
        assert!(parse_url("s3://jobs/a/../b").is_err());
        assert!(parse_url("s3://jobs/a//b").is_err());
    }
}
