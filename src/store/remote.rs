//! Stores in an object store: `s3://bucket/key` on AWS S3 or any S3-compatible server
//! (SeaweedFS, MinIO, Ceph), read by the same [`super::StoreVolume`] as a local directory
//! (paper §3: the data lives wherever it is; the rays decide which bricks travel).
//!
//! * **Client.** `object_store`'s S3 client, wrapped by `zarrs_object_store` as zarrs'
//!   asynchronous storage, and driven synchronously (`AsyncToSyncStorageAdapter`) by one
//!   small tokio runtime made on first use. The reads still run only on the producer's
//!   worker threads (Bevy's async compute pool, the import's rayon pool), never on the frame:
//!   a slow store slows convergence, not the frame rate.
//! * **Where.** Path-style requests to `endpoint` (`http://` allowed, for a server on
//!   loopback); without one, `AWS_ENDPOINT_URL` or AWS itself. The region is `AWS_REGION`,
//!   else `us-east-1`.
//! * **Credentials.** `AWS_ACCESS_KEY_ID` / `AWS_SECRET_ACCESS_KEY` (and `AWS_SESSION_TOKEN`)
//!   from the environment sign the requests; without them the requests are anonymous (a
//!   public bucket). Instance-profile credentials are not looked up: that waits on the cloud
//!   metadata endpoint, which a machine outside the cloud never answers.
//! * **Failures.** The client retries a transient error (5xx, a dropped connection) at most
//!   [`MAX_RETRIES`] times within [`RETRY_TIMEOUT`], then the brick's read fails like a
//!   local one: the tile is tried again a few frames later and given up after
//!   [`crate::cache::retry::MAX_TILE_ATTEMPTS`] attempts, drawn coarser.

use std::path::PathBuf;
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use object_store::aws::AmazonS3Builder;
use object_store::prefix::PrefixStore;
use object_store::{BackoffConfig, ClientOptions, RetryConfig};
use zarrs::storage::ReadableStorageTraits;
use zarrs::storage::storage_adapter::async_to_sync::{AsyncToSyncBlockOn, AsyncToSyncStorageAdapter};

use super::StoreError;

/// Retries of one request the S3 client makes on a transient error.
pub const MAX_RETRIES: usize = 3;
/// The longest the client keeps retrying one request.
pub const RETRY_TIMEOUT: Duration = Duration::from_secs(20);

/// The bucket and key prefix of an `s3://bucket/key` address.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct S3Address {
    pub bucket: String,
    pub prefix: String,
}

/// `Some` for an `s3://` address (checked), `None` for anything else (a local path).
pub fn parse_s3(address: &str) -> Option<Result<S3Address, StoreError>> {
    let rest = address.strip_prefix("s3://")?;
    let err = |why: &str| StoreError::Open { store: PathBuf::from(address), why: why.into() };
    let (bucket, prefix) = rest.split_once('/').unwrap_or((rest, ""));
    let prefix = prefix.trim_matches('/');
    Some(if bucket.is_empty() {
        Err(err("no bucket: an S3 store is named s3://bucket/key"))
    } else if !bucket.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-' || c == '.') {
        Err(err("a bucket name has only lower-case letters, digits, '-' and '.'"))
    } else {
        Ok(S3Address { bucket: bucket.to_string(), prefix: prefix.to_string() })
    })
}

struct BlockOn(tokio::runtime::Handle);

impl AsyncToSyncBlockOn for BlockOn {
    fn block_on<F: core::future::Future>(&self, future: F) -> F::Output {
        self.0.block_on(future)
    }
}

/// The runtime the S3 client's futures run on: two threads, made once.
fn runtime() -> Result<tokio::runtime::Handle, String> {
    static RUNTIME: OnceLock<Result<tokio::runtime::Runtime, String>> = OnceLock::new();
    RUNTIME
        .get_or_init(|| {
            tokio::runtime::Builder::new_multi_thread().worker_threads(2).thread_name("gigavoxels-s3").enable_all().build().map_err(|e| e.to_string())
        })
        .as_ref()
        .map(|r| r.handle().clone())
        .map_err(|e| format!("cannot start the S3 client's runtime: {e}"))
}

/// Opens the object store under `address` (`s3://bucket/key`) for reading.
pub fn open_s3(address: &str, endpoint: Option<&str>) -> Result<Arc<dyn ReadableStorageTraits>, StoreError> {
    let S3Address { bucket, prefix } = match parse_s3(address) {
        Some(a) => a?,
        None => return Err(StoreError::Open { store: PathBuf::from(address), why: "not an s3://bucket/key address".into() }),
    };
    let err = |why: String| StoreError::Open { store: PathBuf::from(address), why };
    let env = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
    let retry = RetryConfig { backoff: BackoffConfig::default(), max_retries: MAX_RETRIES, retry_timeout: RETRY_TIMEOUT };
    let client = ClientOptions::new().with_connect_timeout(Duration::from_secs(5)).with_timeout(Duration::from_secs(60));
    let mut builder = AmazonS3Builder::from_env().with_bucket_name(&bucket).with_retry(retry).with_client_options(client);
    if env("AWS_REGION").is_none() && env("AWS_DEFAULT_REGION").is_none() {
        builder = builder.with_region("us-east-1");
    }
    if let Some(endpoint) = endpoint.map(str::to_string).or_else(|| env("AWS_ENDPOINT_URL")) {
        if !(endpoint.starts_with("http://") || endpoint.starts_with("https://")) {
            return Err(err(format!("endpoint {endpoint:?} is not an http:// or https:// URL")));
        }
        builder = builder.with_allow_http(endpoint.starts_with("http://")).with_endpoint(endpoint);
    }
    if env("AWS_ACCESS_KEY_ID").is_none() {
        builder = builder.with_skip_signature(true);
    }
    let s3 = builder.build().map_err(|e| err(e.to_string()))?;
    let store = zarrs_object_store::AsyncObjectStore::new(PrefixStore::new(s3, prefix.as_str()));
    Ok(Arc::new(AsyncToSyncStorageAdapter::new(Arc::new(store), BlockOn(runtime().map_err(err)?))))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn s3_addresses_parse_or_name_what_is_wrong() {
        assert_eq!(parse_s3("s3://scans/brain/2048.zarr").unwrap().unwrap(), S3Address { bucket: "scans".into(), prefix: "brain/2048.zarr".into() });
        assert_eq!(parse_s3("s3://scans").unwrap().unwrap().prefix, "");
        assert!(parse_s3("/data/brain.zarr").is_none());
        assert!(parse_s3("s3:///x").unwrap().unwrap_err().to_string().contains("no bucket"));
        assert!(parse_s3("s3://Scans/x").unwrap().unwrap_err().to_string().contains("lower-case"));
        let e = open_s3("s3://scans/x", Some("ftp://host")).err().unwrap().to_string();
        assert!(e.contains("ftp://host") && e.contains("s3://scans/x"), "{e}");
    }
}
